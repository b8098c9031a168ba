"""lsmetro: large-scale metrology on ROS 2, from the command line.

Worked example (a whole simulated inspection, survey to report)::

    lsmetro demo --out demo_out

Step by step::

    lsmetro simulate rlshs-field --out out/field_bag --seed 1
    lsmetro bag info out/field_bag
    lsmetro field build out/field_bag --out out/field.yaml --report out/field.json
    lsmetro simulate rlshs-mnct --out out/mnct_bag --seed 1
    lsmetro calibrate lsmetro out/mnct_bag --out out/calib.yaml --report out/calib.json
    lsmetro simulate rlshs-inspection --out out/insp_bag
    lsmetro globalize out/insp_bag --calib out/calib.yaml --field out/field.yaml --out out/glob
    lsmetro run globalizer --ros-args -p calibration_file:=out/calib.yaml ...

Every subcommand has its own ``--help``.  Errors print one ``error: ...`` line and exit 1.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from lsmetro_ros import __version__
from lsmetro_ros.errors import LsmetroError


def build_parser() -> argparse.ArgumentParser:
    """The parser with every subcommand module of this package registered.

    A subcommand module in ``lsmetro_ros/cli/`` defines ``register(subparsers)``, which adds
    its parser and sets ``func`` (called with the parsed namespace, returns an exit code).
    Modules import their heavy dependencies inside ``func``, so that ``--help`` stays fast.
    """
    parser = argparse.ArgumentParser(
        prog='lsmetro', description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--version', action='version', version=f'lsmetro_ros {__version__}')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    for mod in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if mod.name.startswith('_'):
            continue
        module = importlib.import_module(f'{__name__}.{mod.name}')
        if hasattr(module, 'register'):
            module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``lsmetro`` command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, 'func', None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except LsmetroError as e:
        print(f'error: {e}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
