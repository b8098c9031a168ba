"""The acceptance tests behind ``lsmetro verify``: inputs -> numbers -> verdict.

Each ``*_test`` returns a dict ``{'test', 'procedure', 'criterion', 'passed', 'results'}``
(numbers in mm where the key says so).  Inputs are a bag directory (``read_payloads``; the
scenario and seed come from the ``truth.yaml`` beside it, which the simulation writes) or a
built-in scenario and seed run in memory.  The field and calibration default to the files
given, else the true ones of the simulation (said so in ``results['extrinsics']``).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from lsmetro_ros.errors import InputError
from lsmetro_ros.verify import common as cm

SSE_PROCEDURE = (
    'VDI/VDE 2634-3 sphere spacing as RLSHS §5.4: the metric tool at several placements '
    'through the volume; every sphere fitted in its scans (RLSHS §3.2), mapped to world by '
    'field x ICS pose x calibration, views fused; per placement the distances D1 (S1-S2) and '
    'D2 (S3-S4) against their calibrated values (lsmetro: the pose shots of a placement '
    'refined with the tool plate seen in every scan). MPE = max |error|, ME = mean |error| per '
    'distance; predicted sigma of each distance from the joint covariance; whitened errors '
    'tested against chi-square (alpha 0.01).')
TRANSFER_PROCEDURE = (
    'Station transfer error of the GCPs (RLSHS Table 6, core/fieldbuild.transfer_errors): '
    'for every GCP seen from station k >= 2, the distance between station k\'s own '
    'measurement mapped with T_world_tracker_k and the field\'s world coordinates of the '
    'GCP; MPE = max, ME = mean over stations and GCPs.')


def _source(bag, scenario, seed, *, grid_spacing_m=None):
    """(events, cell) from a bag (+ its truth.yaml) or a scenario run in memory."""
    from lsmetro_ros.sim.cell import Cell

    if bag is not None:
        from lsmetro_ros.io.bag import read_payloads
        from lsmetro_ros.io.fileio import load_yaml

        bag = Path(bag)
        tp = bag / 'truth.yaml'
        if not tp.is_file():
            raise InputError('bag', 'a simulated bag with truth.yaml beside metadata.yaml '
                             '(scenario, seed, certificates)', str(bag))
        truth = load_yaml(tp)
        cell = Cell(truth['scenario'], seed=int(truth['seed']))
        return list(read_payloads(bag)), cell
    if scenario is None:
        raise InputError('scenario', 'a scenario name or --bag', None)
    cell = Cell(scenario, seed=int(seed), grid_spacing_m=grid_spacing_m)
    return cell.events(), cell


def _extrinsics(cell, field_file, calib_file):
    from lsmetro_ros.io.extrinsics import read_calibration, read_field

    fld = read_field(field_file) if field_file else cell.true_field()
    cal = read_calibration(calib_file) if calib_file else cell.true_calibration()
    src = {'field': str(field_file) if field_file else 'true (simulation)',
           'calibration': str(calib_file) if calib_file else 'true (simulation)'}
    return fld, cal, src


def sse_test(*, bag=None, scenario: str | None = 'rlshs-sse', seed: int = 1,
             field_file=None, calib_file=None, config: str = 'rlshs',
             pose_mode: str = 'dwell', mpe_limit_mm: float | None = None,
             grid_spacing_m: float | None = None, plate_aid: bool = True,
             progress=None) -> dict[str, Any]:
    """The SSE acceptance test (see :data:`SSE_PROCEDURE`); ``plate_aid`` refines the pose
    shots of each placement with the tool's plate (the config's flatness)."""
    from lsmetro_ros.reproduce import rlshs
    from lsmetro_ros.verify import sse

    cfg = cm.load_config(config)
    sc = rlshs.sse_config(cfg)
    if mpe_limit_mm is not None:
        sc['mpe_limit_m'] = float(mpe_limit_mm) * 1e-3
    events, cell = _source(bag, scenario, seed, grid_spacing_m=grid_spacing_m)
    fld, cal, src = _extrinsics(cell, field_file, calib_file)
    truth = {i: np.asarray(r['xyz']) for i, r in cell.targets.items()
             if r['type'] in ('ceramic_sphere', 'tooling_ball')}
    pa = sc['plate_aid'] if plate_aid else None
    fits = None
    if pa is not None:
        from lsmetro_ros.verify import centres as ce
        fits = ce.fit_scans(events, nominal_radius=sc['nominal_radius'],
                            sigma=sc['scanner_sigma'], plate=True, progress=progress)
    o = sse.sse_from_events(events, cell.certificates(), T_world_station=cm.station_poses(fld),
                            T_ics_scanner=cal.T_ics_scanner, cov_ics_scanner=cal.covariance,
                            reference=cell.setup_plan(), pairs=sc['pairs'],
                            mpe_limit_m=sc['mpe_limit_m'],
                            pose_mode=pose_mode, nominal_radius=sc['nominal_radius'],
                            scanner_sigma=sc['scanner_sigma'], truth=truth,
                            gate_m=sc['gate_m'], fits=fits, plate_aid=pa, progress=progress)
    return sse_result(o, sc['mpe_limit_m'], extrinsics=src, pose_mode=pose_mode,
                      plate_aid=pa is not None)


def sse_result(o, mpe_limit_m: float, **extra) -> dict[str, Any]:
    """The result dict of an :class:`~lsmetro_ros.verify.sse.SseOutcome`."""
    rows = [{'placement': r.placement, 'distance': r.name, 'calibrated_mm': r.calibrated_m * 1e3,
             'measured_mm': r.measured_m * 1e3, 'error_mm': r.error_m * 1e3,
             'sigma_mm': None if r.sigma_m is None else r.sigma_m * 1e3,
             'true_mm': None if r.true_m is None else r.true_m * 1e3}
            for r in o.spacing.rows]
    per = {k: {kk: (vv * 1e3 if kk in ('mpe', 'me', 'mean', 'std') else vv)
               for kk, vv in v.items()} for k, v in o.spacing.per_distance.items()}
    return {'test': 'sse', 'procedure': SSE_PROCEDURE,
            'criterion': f'every |spacing error| <= {mpe_limit_m * 1e3:.3f} mm',
            'passed': bool(o.spacing.passed),
            'results': {'mpe_mm': o.spacing.mpe_m * 1e3, 'me_mm': o.spacing.me_m * 1e3,
                        'per_distance_mm': per, 'rows': rows, 'chi2': o.test,
                        'n_scans': o.n_scans, 'n_views': o.n_views, **extra}}


def transfer_test(*, bag=None, scenario: str | None = 'rlshs-field', seed: int = 1,
                  method: str | None = None, config: str = 'rlshs',
                  mpe_limit_mm: float | None = None, progress=None) -> dict[str, Any]:
    """The station-transfer acceptance test (see :data:`TRANSFER_PROCEDURE`)."""
    from lsmetro_ros.core import fieldbuild as fb
    from lsmetro_ros.core.verify import transfer_check

    cfg = cm.load_config(config).get('transfer', {})
    method = method or cfg.get('method', 'lsmetro')
    lim = float(mpe_limit_mm if mpe_limit_mm is not None else cfg.get('mpe_limit_mm', 0.2))
    events, cell = _source(bag, scenario, seed)
    meas = fb.measurements_from_rows(cm.tracker_rows(events))
    T_true = np.array([cell.T_world[n] for n in meas.station_names])
    X_true = np.array([cell.targets[i]['xyz'] for i in meas.gcp_ids])
    b = fb.build_field(meas, cm.bar_calibrations(cell.certificates()), method=method,
                       methods=(method,), truth=(T_true, X_true), progress=progress)
    chk = transfer_check(b.report['methods'][method]['transfer_error_mm'],
                         mpe_limit_m=lim * 1e-3)
    m = b.report['methods'][method]
    return {'test': 'transfer', 'procedure': TRANSFER_PROCEDURE,
            'criterion': f'every GCP transfer error <= {lim:.3f} mm', 'passed': chk['passed'],
            'results': {**chk, 'method': method, 'gcp_rms_error_mm': m.get('gcp_rms_error_mm'),
                        'crlb_gcp_rms_mm': b.report.get('crlb_gcp_rms_mm'),
                        'rejected': len(b.rejected)}}
