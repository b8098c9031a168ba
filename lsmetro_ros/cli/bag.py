"""``lsmetro bag info BAG_DIR [--json]`` and ``lsmetro bag recover BAG --out FIXED``.

Example::

    lsmetro bag info bags/rlshs-field
    lsmetro bag info bags/rlshs-field --json
    lsmetro bag recover out/crashed_bag --out out/fixed_bag

``info`` reads every record of the bag and checks every chunk's CRC: a damaged chunk is one
``error: ...`` line naming the chunk, exit code 1.  A bag whose recording was killed (no
metadata.yaml, no MCAP summary) or whose file is cut gives what it holds before the damage,
with one ``damaged: ... recovered N messages up to t = ...`` line (exit code 0).

``recover`` writes a complete bag (MCAP summary and index, CRCs, metadata.yaml with the
right counts) of every whole message of a damaged one, leaving out (and naming) chunks whose
CRC fails; written beside FIXED under a temporary name and renamed into place.  FIXED must
not exist and must not lie inside BAG.  See docs/bags.md.
"""
from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser('bag', help='inspect and recover rosbag2 (MCAP) bags',
                       description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    bsub = p.add_subparsers(dest='bag_command', metavar='ACTION', required=True)
    info = bsub.add_parser('info', help='topics, types, counts and duration; CRCs checked')
    info.add_argument('bag_dir', metavar='BAG_DIR')
    info.add_argument('--json', action='store_true', help='print one JSON object')
    info.set_defaults(func=_info)
    rec = bsub.add_parser('recover', help='a complete bag from a damaged or unclosed one')
    rec.add_argument('bag_dir', metavar='BAG')
    rec.add_argument('--out', required=True, metavar='FIXED',
                     help='the new bag directory (must not exist, not inside BAG)')
    rec.add_argument('--json', action='store_true', help='print one JSON object')
    rec.set_defaults(func=_recover)


def _info(args) -> int:
    import json

    from lsmetro_ros.io.bag import bag_info, format_info

    # the recovery line of a damaged bag is part of the output ('damaged:', "recovery")
    info = bag_info(args.bag_dir, on_warning=lambda line: None)
    print(json.dumps(info) if args.json else format_info(info))
    return 0


def _recover(args) -> int:
    import json

    from lsmetro_ros.io.bag import recover_bag

    res = recover_bag(args.bag_dir, args.out)
    if args.json:
        print(json.dumps(res))
    else:
        state = res['recovery'] or 'the input was not damaged'
        print(f'bag recover: wrote {res["output"]}: {res["messages"]} messages on '
              f'{len(res["topics"])} topics ({state})')
    return 0
