"""``lsmetro bag info BAG_DIR [--json]``: topics, types, counts and duration of a bag.

Example::

    lsmetro bag info bags/rlshs-field
    lsmetro bag info bags/rlshs-field --json

A missing directory, a directory without metadata.yaml (a recording that was not closed) or
a truncated MCAP file gives one ``error: ...`` line and exit code 1.
"""
from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser('bag', help='inspect rosbag2 (MCAP) bags', description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    bsub = p.add_subparsers(dest='bag_command', metavar='ACTION', required=True)
    info = bsub.add_parser('info', help='topics, types, counts and duration')
    info.add_argument('bag_dir', metavar='BAG_DIR')
    info.add_argument('--json', action='store_true', help='print one JSON object')
    info.set_defaults(func=_info)


def _info(args) -> int:
    import json

    from lsmetro_ros.io.bag import bag_info, format_info

    info = bag_info(args.bag_dir)
    print(json.dumps(info) if args.json else format_info(info))
    return 0
