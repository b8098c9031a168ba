r"""``lsmetro run NODE [--ros-args ...]``: run one node, as ``ros2 run lsmetro_ros NODE`` does.

Example::

    lsmetro run sim_clock --ros-args -p rate:=20.0
    lsmetro run laser_tracker --ros-args --params-file config/params/laser_tracker.yaml \
        -p scenario:=rlshs-field -p seed:=3
    lsmetro run recorder --ros-args -p output:=out/my_bag

The nodes are the modules of ``lsmetro_ros/nodes/`` (``lsmetro run --list``).
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from lsmetro_ros.errors import InputError


def list_nodes() -> list[str]:
    """Names of the runnable nodes (modules of lsmetro_ros.nodes with a ``main``)."""
    import lsmetro_ros.nodes as pkg

    names = []
    for m in pkgutil.iter_modules(pkg.__path__):
        if m.name.startswith('_'):
            continue
        names.append(m.name)
    return sorted(names)


def node_main(name: str):
    """The ``main(args=None)`` of node ``name``; an unknown name raises InputError."""
    nodes = list_nodes()
    if name not in nodes:
        raise InputError('NODE', f'one of: {", ".join(nodes)}', repr(name))
    module = importlib.import_module(f'lsmetro_ros.nodes.{name}')
    if not hasattr(module, 'main'):
        raise InputError('NODE', f'a node module with main() (lsmetro_ros/nodes/{name}.py)',
                         'a module without main')
    return module.main


def register(sub) -> None:
    p = sub.add_parser('run', help='run one node (like ros2 run lsmetro_ros NODE)',
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('node', metavar='NODE', nargs='?', help='node name (see --list)')
    p.add_argument('--list', action='store_true', help='list the nodes and exit')
    p.add_argument('ros_args', nargs=argparse.REMAINDER,
                   help='--ros-args ... (passed to rclpy.init)')
    p.set_defaults(func=run)


def run(args) -> int:
    if args.list or not args.node:
        print('\n'.join(list_nodes()))
        return 0 if args.list else 2
    main = node_main(args.node)
    return int(main(args=[f'lsmetro_ros/{args.node}'] + list(args.ros_args)) or 0)


if __name__ == '__main__':  # python -m lsmetro_ros.cli.run NODE ... (used by lsmetro launch)
    from lsmetro_ros.errors import LsmetroError

    try:
        sys.exit(int(node_main(sys.argv[1])(args=[f'lsmetro_ros/{sys.argv[1]}'] + sys.argv[2:])
                     or 0))
    except LsmetroError as e:
        print(f'error: {e}', file=sys.stderr)
        sys.exit(1)
    except IndexError:
        print('usage: python -m lsmetro_ros.cli.run NODE [--ros-args ...]', file=sys.stderr)
        sys.exit(2)
