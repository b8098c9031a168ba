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
import traceback
import warnings

from lsmetro_ros import __version__
from lsmetro_ros.errors import LsmetroError


class _Parser(argparse.ArgumentParser):
    """argparse with a usage error as one ``error:`` line and exit code 1 (every error of
    the catalogue looks the same; ``--help`` shows the usage)."""

    def error(self, message):
        self.exit(1, f'error: {self.prog}: {message} (see {self.prog} --help)\n')


def build_parser() -> argparse.ArgumentParser:
    """The parser with every subcommand module of this package registered.

    A subcommand module in ``lsmetro_ros/cli/`` defines ``register(subparsers)``, which adds
    its parser and sets ``func`` (called with the parsed namespace, returns an exit code).
    Modules import their heavy dependencies inside ``func``, so that ``--help`` stays fast.
    """
    parser = _Parser(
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


def one_line(text: object) -> str:
    """``text`` on one line (a message of several lines joined with ``; ``)."""
    return '; '.join(x.strip() for x in str(text).splitlines() if x.strip())


def bad_input_message(e: BaseException) -> str | None:
    """The one-line message of an exception that bad input (not a bug) causes: a file that
    is missing, unreadable or not what it claims to be; None for any other exception."""
    if isinstance(e, OSError):
        name = e.filename if e.filename is not None else ''
        what = e.strerror or one_line(e) or type(e).__name__
        return f'{name}: {what}' if name else what
    if isinstance(e, UnicodeDecodeError):
        return f'not a text file ({e.reason} at byte {e.start})'
    import yaml

    if isinstance(e, yaml.YAMLError):
        return f'not valid YAML: {one_line(e)}'
    bag_errors: list[type] = []
    try:
        from rosbags.rosbag2 import ReaderError
        bag_errors.append(ReaderError)
    except ImportError:   # rosbags is a dependency; keep the CLI's error path robust anyway
        pass
    try:
        from mcap.exceptions import McapError
        bag_errors.append(McapError)
    except ImportError:
        pass
    if bag_errors and isinstance(e, tuple(bag_errors)):
        return f'not a readable bag: {one_line(e)}'
    return None


def _warning_line(message, category, filename, lineno, file=None, line=None):
    print(f'warning: {one_line(message)}', file=sys.stderr if file is None else file)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``lsmetro`` command.

    An error of the user's input (an :class:`LsmetroError`, a missing or unreadable file, a
    file that is not YAML or not a bag) prints one ``error: ...`` line and returns 1; an
    unexpected exception is a bug: its traceback is printed with a note, and 1 returned.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:   # --help, --version (0), a usage error (1, already printed)
        return int(e.code or 0)
    if not getattr(args, 'func', None):
        parser.print_help()
        return 2
    with warnings.catch_warnings():
        warnings.showwarning = _warning_line
        try:
            return int(args.func(args) or 0)
        except LsmetroError as e:
            print(f'error: {one_line(e)}', file=sys.stderr)
            return 1
        except KeyboardInterrupt:
            print('interrupted', file=sys.stderr)
            return 130
        except Exception as e:  # noqa: BLE001 - bad input gets one line, a bug its traceback
            msg = bad_input_message(e)
            if msg is None:
                traceback.print_exc()
                print(f'error: internal error ({type(e).__name__}), a bug in lsmetro_ros '
                      f'{__version__}: please report it with the traceback above',
                      file=sys.stderr)
            else:
                print(f'error: {msg}', file=sys.stderr)
            return 1


if __name__ == '__main__':
    sys.exit(main())
