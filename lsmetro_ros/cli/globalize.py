r"""``lsmetro globalize BAG_DIR --calib CALIB.yaml --field FIELD.yaml --out OUT_DIR``.

Offline globalization of a recorded bag through the same core as the ``globalizer`` node
(:class:`lsmetro_ros.core.globalize.Globalizer`): the bag's scanner clouds
(``/scanner/points``) and pose stream (``/tracker/ics_pose`` or ``/igps/sensor_pose``,
whichever the bag has, or ``--pose-topic``) are fed in recorded order; the exposure of each
scan comes from ``/scanner/info`` when the bag has it.  OUT_DIR is a new rosbag2 (MCAP)
directory with ``/global/points`` (PointCloud2 in ``world``, float64 x y z, the input
fields, optional ``sigma_*``/``cov_*``) and ``/global/scanner_pose``; beside its
metadata.yaml, ``globalize.json`` holds the counts by drop reason and the provenance.

Example::

    lsmetro simulate rlshs-inspection --out out/insp_bag
    lsmetro globalize out/insp_bag --calib out/insp_bag/calibration_true.yaml \
        --field out/insp_bag/field_true.yaml --out out/insp_global --uncertainty sigma
"""
from __future__ import annotations

import argparse
import sys

from lsmetro_ros.io.topics import POSE_TOPICS


def register(sub) -> None:
    p = sub.add_parser('globalize', help='globalize the scanner clouds of a bag (offline)',
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('bag', metavar='BAG_DIR', help='input bag directory')
    p.add_argument('--calib', required=True, metavar='CALIB.yaml', help='calibration file')
    p.add_argument('--field', required=True, metavar='FIELD.yaml', help='field file')
    p.add_argument('--out', required=True, metavar='OUT_DIR',
                   help='output bag (a new or empty folder, unless --force)')
    p.add_argument('--force', action='store_true',
                   help='write into a non-empty OUT_DIR (only the files of the bag are replaced)')
    p.add_argument('--cloud-topic', default='/scanner/points')
    p.add_argument('--pose-topic', default=None,
                   help=f'default: the one of {" / ".join(POSE_TOPICS)} in the bag')
    p.add_argument('--precision', default='float64', choices=['float64', 'float32'])
    p.add_argument('--uncertainty', default='none', choices=['none', 'sigma', 'covariance'])
    p.add_argument('--scanner-sigma', type=float, default=0.0, metavar='M',
                   help='isotropic scanner point noise (m, 1 sigma) for the uncertainty fields')
    p.add_argument('--max-pose-gap', type=float, default=3.0, metavar='S')
    p.add_argument('--exposure', type=float, default=0.0, metavar='S',
                   help='exposure when the bag has no /scanner/info (s)')
    p.add_argument('--stability-translation', type=float, default=200e-6, metavar='M')
    p.add_argument('--stability-rotation', type=float, default=2e-3, metavar='RAD')
    p.add_argument('--stability-chi2', type=float, default=22.46, metavar='X',
                   help='Mahalanobis gate on the motion between poses (0: off)')
    p.set_defaults(func=run)


def globalize_bag(bag, out, *, calib, field, cloud_topic='/scanner/points', pose_topic=None,
                  config=None, progress=True, force: bool = False) -> dict:
    """Globalize ``bag`` into the new bag ``out``; returns the report (also written to
    ``out/globalize.json``).  The bag is staged beside ``out`` and renamed into place when
    complete (io/outputs.py): a failed run leaves no bag, a non-empty ``out`` is refused
    unless ``force``, and so is an ``out`` inside an input."""
    from lsmetro_ros.io.fileio import write_json_atomic
    from lsmetro_ros.io.outputs import staged_dir

    with staged_dir(out, command='lsmetro globalize', force=force, inputs=(bag, calib, field),
                    make=False, reuse=False) as stage:
        report = _globalize_into(bag, stage, calib=calib, field=field,
                                 cloud_topic=cloud_topic, pose_topic=pose_topic,
                                 config=config, progress=progress)
        report['output'] = str(out)
        write_json_atomic(stage / 'globalize.json', report)
    return report


def _globalize_into(bag, out, *, calib, field, cloud_topic, pose_topic, config,
                    progress) -> dict:
    import json
    import time
    from pathlib import Path

    from lsmetro_ros.core import globalize as G
    from lsmetro_ros.errors import FileFormatError
    from lsmetro_ros.io.bag import BagWriter, bag_info, read_raw
    from lsmetro_ros.io.extrinsics import read_calibration, read_field
    from lsmetro_ros.io.fileio import provenance, write_json_atomic

    cfg = config or G.GlobalizerConfig()
    ext = G.Extrinsics.from_files(read_calibration(calib, child=cfg.scanner_frame),
                                  read_field(field, world_frame=cfg.world_frame),
                                  {'calibration_file': str(calib), 'field_file': str(field)})
    info = bag_info(bag)
    topics = info['topics']
    if pose_topic is None:
        pose_topic = next((t for t in POSE_TOPICS if t in topics), None)
        if pose_topic is None:
            raise FileFormatError(bag, f'no pose topic ({", ".join(POSE_TOPICS)}) in the bag')
    for t in (cloud_topic, pose_topic):
        if t not in topics:
            raise FileFormatError(bag, f'topic {t} is not in the bag ({sorted(topics)})')
    n_clouds = topics[cloud_topic]['count']
    drops: list[tuple[str, str]] = []
    ts = None
    out = Path(out)
    t0 = time.monotonic()
    seen = [0]
    with BagWriter(out) as w:
        w.add_topic('/global/points', 'sensor_msgs/msg/PointCloud2')
        w.add_topic('/global/scanner_pose', 'geometry_msgs/msg/PoseWithCovarianceStamped')

        def emit(gc: G.GlobalCloud) -> None:
            w.write_raw('/global/points', gc.stamp_ns, bytes(gc.message))
            w.write_raw('/global/scanner_pose', gc.stamp_ns, G.pose_with_covariance_cdr(
                stamp_ns=gc.stamp_ns, frame_id=cfg.world_frame, T=gc.T_world_scanner,
                covariance=gc.cov_world_scanner))

        from lsmetro_ros.core import _affine_jit

        _affine_jit.set_threads(_affine_jit.DEFAULT_THREADS)
        _affine_jit.warm_up()       # the compiled point loop (loaded from its cache)
        core = G.Globalizer(ext, cfg, emit=emit, on_drop=lambda r, d: drops.append((r, d)))
        wanted = [cloud_topic, pose_topic] + (['/scanner/info'] if '/scanner/info' in topics
                                              else [])
        for topic, msgtype, _t_ns, data in read_raw(bag, wanted):
            if topic == cloud_topic:
                core.add_cloud(data)
                seen[0] += 1
                if progress and (seen[0] % 10 == 0 or seen[0] == n_clouds):
                    print(f'globalize: {seen[0]}/{n_clouds} clouds, '
                          f'{core.counters["published"]} out', file=sys.stderr)
            elif topic == pose_topic:
                try:
                    core.add_pose(*G.parse_pose_cdr(data))
                except G.CloudRejected as e:
                    core.drop(e.reason, e.detail)
            else:
                if ts is None:
                    from lsmetro_ros.io.bag import typestore

                    ts = typestore()
                try:
                    d = json.loads(ts.deserialize_cdr(data, msgtype).data)
                    core.set_exposure(int(d['stamp_ns']), int(d['exposure_ns']))
                except (ValueError, KeyError, TypeError):
                    pass
        core.flush()
    report = {
        'bag': str(bag), 'output': str(out), 'cloud_topic': cloud_topic,
        'pose_topic': pose_topic, 'clouds_in': seen[0], 'counters': dict(core.counters),
        'drops': [{'reason': r, 'detail': d} for r, d in drops[:1000]],
        'config': {k: getattr(cfg, k) for k in cfg.__dataclass_fields__},
        'elapsed_s': time.monotonic() - t0,
        'provenance': provenance('lsmetro globalize', {'bag': bag, 'calibration': calib,
                                                       'field': field}),
    }
    write_json_atomic(out / 'globalize.json', report)
    return report


def run(args) -> int:
    from lsmetro_ros.core.globalize import GlobalizerConfig

    cfg = GlobalizerConfig(
        precision={'float64': 'f8', 'float32': 'f4'}[args.precision],
        uncertainty=args.uncertainty, scanner_sigma_m=args.scanner_sigma,
        max_pose_gap_ns=int(args.max_pose_gap * 1e9), exposure_ns=int(args.exposure * 1e9),
        max_motion_m=args.stability_translation, max_motion_rad=args.stability_rotation,
        max_chi2=args.stability_chi2 if args.stability_chi2 > 0 else float('inf'),
        max_pending=1_000_000)
    rep = globalize_bag(args.bag, args.out, calib=args.calib, field=args.field,
                        cloud_topic=args.cloud_topic, pose_topic=args.pose_topic, config=cfg,
                        force=args.force)
    c = rep['counters']
    dropped = {k[len('dropped_'):]: v for k, v in c.items() if k.startswith('dropped_')}
    print(f'globalize: {c["published"]} of {rep["clouds_in"]} clouds into {args.out}'
          + (f'; dropped {dropped}' if dropped else ''), file=sys.stderr)
    return 0
