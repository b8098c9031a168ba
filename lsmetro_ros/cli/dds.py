"""``lsmetro dds clean``: free the shared memory of DDS processes that died.

A node or test process that is killed leaves its Fast DDS shared-memory segment in
``/dev/shm`` (256 MB each with the package's transport profile), and the memory stays taken
until the file is removed.  ``clean`` removes only segments whose owner is dead (their lock
is free), so it is safe to run while other ROS 2 programs are running.

Example::

    lsmetro dds clean             # remove dead segments, print what was freed
    lsmetro dds clean --dry-run   # only list them
    lsmetro dds clean --json
"""
from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser('dds', help='DDS housekeeping (dead shared-memory segments)',
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    dsub = p.add_subparsers(dest='dds_command', metavar='ACTION', required=True)
    c = dsub.add_parser('clean', help='remove shared-memory segments of dead processes')
    c.add_argument('--dry-run', action='store_true', help='list, do not remove')
    c.add_argument('--json', action='store_true', help='print one JSON object')
    c.add_argument('--dir', default='/dev/shm', help='shared-memory directory (/dev/shm)')
    c.add_argument('--min-age', type=float, default=30.0, metavar='S',
                   help='leave segments younger than S seconds (default 30)')
    c.set_defaults(func=_clean)


def _clean(args) -> int:
    import json
    from pathlib import Path

    from lsmetro_ros.io.dds_shm import clean, segments

    gone = clean(Path(args.dir), dry_run=args.dry_run, min_age_s=args.min_age)
    alive = [s for s in segments(Path(args.dir)) if s.alive]
    freed = sum(s.size for s in gone)
    if args.json:
        print(json.dumps({'removed' if not args.dry_run else 'dead': [str(s.path) for s in gone],
                          'bytes': freed, 'alive': len(alive), 'dry_run': args.dry_run}))
    else:
        verb = 'would remove' if args.dry_run else 'removed'
        print(f'dds clean: {verb} {len(gone)} dead segment(s), {freed / 2**20:.1f} MiB; '
              f'{len(alive)} in use left alone')
    return 0
