"""Sphere spacing error (VDI/VDE 2634-3 as RLSHS §5.4 applies it) from a scan run.

Procedure (:func:`sse_from_events`): every scan's spheres fitted in the scanner frame
(RLSHS §3.2 chain, core/sphere_fit.py); each scan's ``T_world_scanner`` from the field's
station pose, the tracker's ICS pose shot(s) and the calibration; the views of each sphere
fused; per placement of the metric tool the distances D1 (S1-S2) and D2 (S3-S4) against
their calibrated values.  Pass: every |error| <= the config's MPE (0.2 mm, as the paper).

The predicted standard deviation of every distance comes from the joint covariance of the
centres (shared field and calibration terms included), and the normalised errors of all
distances of a run are tested jointly (Mahalanobis, chi-square with one degree of freedom
per distance).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lsmetro_ros.core import verify as vf
from lsmetro_ros.errors import InputError
from lsmetro_ros.io import topics as tp
from lsmetro_ros.verify import centres as ce

DEFAULT_PAIRS = (('D1', 1, 2), ('D2', 3, 4))


@dataclass
class SseOutcome:
    """One SSE run: the spacing result (m), distances' joint covariance, the fused spheres
    (labels, centres, covariance), their errors against truth, and the joint test."""

    spacing: vf.SpacingResult
    cov_d: np.ndarray
    labels: list
    centres: np.ndarray
    cov_centres: np.ndarray
    sphere_errors: np.ndarray | None = None
    test: dict[str, Any] | None = None
    n_scans: int = 0
    n_views: int = 0
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def errors_m(self) -> np.ndarray:
        """Distance errors of the rows (m)."""
        return np.array([r.error_m for r in self.spacing.rows])

    @property
    def sigmas_m(self) -> np.ndarray:
        """Predicted sigmas of the distances (m)."""
        return np.sqrt(np.diag(self.cov_d))


def tool_layout(certificates: dict, *, prefix: str = 'tool_'):
    """``{artifact: {local id: global id}}`` and ``{artifact: {local id: cert xyz}}`` of the
    metric-tool placements in a cell's certificates (ids are ``id_base + local``)."""
    ids, pts = {}, {}
    for name, a in certificates['artifacts'].items():
        if not name.startswith(prefix):
            continue
        gids = sorted(int(i) for i in a['points'])
        base = min(gids) - 1
        ids[name] = {g - base: g for g in gids}
        pts[name] = {g - base: np.asarray(a['points'][g] if g in a['points'] else
                                          a['points'][str(g)], dtype=np.float64)
                     for g in gids}
    if not ids:
        raise InputError('certificates', f'artifacts named {prefix}*', sorted(
            certificates['artifacts']))
    return ids, pts


def sse_from_events(events, certificates: dict, *, T_world_station: dict,
                    T_ics_scanner, cov_ics_scanner, reference: dict,
                    pairs=DEFAULT_PAIRS, mpe_limit_m: float = 2e-4,
                    pose_mode: str = 'dwell', nominal_radius: float = 0.0127,
                    scanner_sigma: float | None = None, fits=None, truth: dict | None = None,
                    calibration_sigma_m: float = 0.0, gate_m: float = 0.005,
                    plate_aid: dict | None = None, pose_topic: str = tp.TRACKER_ICS_POSE,
                    max_gap_ns: int = 3_000_000_000, progress=None) -> SseOutcome:
    """The SSE test on one run's events.

    T_world_station : ``{station: (T, cov)}`` (the field); T_ics_scanner / cov : calibration;
    reference : ``{global sphere id: (3,) m}`` approximate sphere positions for labelling
    (the set-up plan; in simulation the true centres); truth : optional ``{id: true centre}``
    for the sphere errors; fits : pre-computed :func:`centres.fit_scans` output (the fits do
    not depend on the extrinsics, so several methods can share them).
    plate_aid : ``{'flatness_rad', 'flatness_m'}`` to refine the pose shots of each placement
        with the tool's plate seen in every scan (:mod:`lsmetro_ros.verify.plane_aid`; the
        fits must carry ``plate``: ``fit_scans(..., plate=True)``).
    """
    ids, cert = tool_layout(certificates)
    if fits is None:
        fits = ce.fit_scans(events, nominal_radius=nominal_radius, sigma=scanner_sigma,
                            progress=progress)
    poses = ce.scan_poses(events, pose_mode=pose_mode, pose_topic=pose_topic,
                          max_gap_ns=max_gap_ns)
    obs = with_exposure_errors([ce.CentreObs(**vars(o)) for o in fits], certificates)
    kept, pw, Cw = ce.world_centres(obs, poses,
                                    T_world_station=T_world_station,
                                    T_ics_scanner=T_ics_scanner,
                                    cov_ics_scanner=cov_ics_scanner)
    if not kept:
        n_scans = sum(1 for e in events if ce._topic(e)[1] == tp.SCANNER_POINTS)
        raise InputError('events', 'scans with fitted spheres and an ICS pose of a resting '
                         'scanner', f'{n_scans} scans, {len(fits)} sphere fits, '
                         f'{len(poses)} scans with a pose')
    labels = ce.label_by_reference(pw, reference, gate_m=gate_m)
    n_aided = 0
    if plate_aid is not None:
        override, cross, n_aided = _plate_aid(kept, labels, ids, T_world_station,
                                              T_ics_scanner, plate_aid)
        if override:
            kept, pw, Cw = ce.world_centres(kept, poses, T_world_station=T_world_station,
                                            T_ics_scanner=T_ics_scanner,
                                            cov_ics_scanner=cov_ics_scanner,
                                            pose_override=override, cross_cov=cross)
            labels = ce.label_by_reference(pw, reference, gate_m=gate_m)
    lab, fused, C = ce.fuse_spheres(pw, Cw, labels)
    where = {g: k for k, g in enumerate(lab)}
    entries = []  # (placement, name, local a, local b, index a, index b, calibrated m)
    for art in sorted(ids):
        for name, a, b in pairs:
            ga, gb = ids[art].get(a), ids[art].get(b)
            if ga in where and gb in where:
                entries.append((art, name, a, b, where[ga], where[gb],
                                float(np.linalg.norm(cert[art][a] - cert[art][b]))))
    if not entries:
        raise InputError('events', 'both spheres of a calibrated pair in some placement',
                         f'spheres found: {sorted(lab)}')
    d, cov_d = vf.distances_covariance(fused, C, [(e[4], e[5]) for e in entries])
    cov_d = cov_d + np.eye(len(d)) * calibration_sigma_m ** 2
    rows = []
    for (art, name, a, b, _i, _j, cal), dk, sk in zip(entries, d, np.sqrt(np.diag(cov_d)),
                                                    strict=True):
        tru = None
        if truth is not None and ids[art][a] in truth and ids[art][b] in truth:
            tru = float(np.linalg.norm(truth[ids[art][a]] - truth[ids[art][b]]))
        rows.append(vf.SpacingRow(art, name, a, b, cal, float(dk), float(sk), tru))
    spacing = vf.SpacingResult(rows, float(mpe_limit_m))
    for name in dict.fromkeys(r.name for r in rows):
        e = np.array([r.error_m for r in rows if r.name == name])
        spacing.per_distance[name] = {
            'mpe': float(np.abs(e).max()), 'me': float(np.abs(e).mean()),
            'mean': float(e.mean()), 'std': float(e.std(ddof=1)) if e.size > 1 else 0.0,
            'n': int(e.size), 'pass': bool(np.all(np.abs(e) <= mpe_limit_m))}
    errs = np.array([r.error_m for r in rows])
    test = vf.mahalanobis_test(errs, cov_d)
    sph_err = None
    if truth is not None:
        sph_err = np.array([fused[k] - truth[g] for k, g in enumerate(lab)])
    return SseOutcome(spacing, cov_d, lab, fused, C, sph_err, test,
                      n_scans=len({o.scan_id for o in kept}), n_views=len(kept),
                      info={'pose_mode': pose_mode, 'unlabelled': labels.count(None),
                            'plate_aided_placements': n_aided})


def with_exposure_errors(obs, certificates) -> list:
    """The fitted centres' (and plates') covariances plus the systematic error of their
    exposure from the scanner's published error model (``rig.scanner`` of the certificates:
    per-exposure strain and rigid sigmas; core.sphere_fit.exposure_covariance and
    plane_exposure_covariance).  Without a model the fits' own (white noise) stay.  The
    correlation between spheres and plate of one exposure is left out (one sphere per scan
    in the SSE layouts)."""
    from lsmetro_ros.core.calibration import scanner_model_from_certificates
    from lsmetro_ros.core.sphere_fit import exposure_covariance, plane_exposure_covariance

    model = scanner_model_from_certificates(certificates)
    if model is None:
        return obs
    kw = dict(strain_sigma=model['per_scan_strain'],
              translation_sigma=model['per_scan_translation_m'],
              rotation_sigma=model['per_scan_rotation_rad'])
    for o in obs:
        o.cov_scanner = np.asarray(o.cov_scanner) + exposure_covariance(
            np.asarray(o.centre_scanner)[None], **kw)
        if o.plate is not None:
            point, normal, cov_n, var_o = o.plate
            dn, do = plane_exposure_covariance(point, normal, **kw)
            o.plate = (point, normal, np.asarray(cov_n) + dn, float(var_o) + do)
    return obs


def _plate_aid(kept, labels, ids, T_world_station, T_ics_scanner, opts):
    """Posterior pose shots per placement from the plate (see plane_aid)."""
    from lsmetro_ros.errors import DegenerateError
    from lsmetro_ros.verify.plane_aid import refine_poses

    owner = {g: art for art, m in ids.items() for g in m.values()}
    by_art: dict[str, dict] = {}
    for o, lab in zip(kept, labels, strict=True):
        if lab is None or o.plate is None or lab not in owner:
            continue
        by_art.setdefault(owner[lab], {})[o.scan_id] = o
    override, cross, n = {}, {}, 0
    for _art, scans in by_art.items():
        items = [{'key': o.pose_key, 'T_world_station': T_world_station[o.station][0],
                  'T_station_ics': o.T_station_ics, 'cov_station_ics': o.cov_station_ics,
                  'T_ics_scanner': np.asarray(T_ics_scanner), 'point': o.plate[0],
                  'normal': o.plate[1], 'cov_normal': o.plate[2], 'var_offset': o.plate[3]}
                 for o in scans.values()]
        try:
            keys, post, P = refine_poses(items, flatness_rad=float(opts['flatness_rad']),
                                         flatness_m=float(opts['flatness_m']))
        except DegenerateError:
            continue
        n += 1
        for i, ka in enumerate(keys):
            override[ka] = (post[ka], P[6 * i:6 * i + 6, 6 * i:6 * i + 6])
            for j, kb in enumerate(keys):
                if j > i:
                    cross[(ka, kb)] = P[6 * i:6 * i + 6, 6 * j:6 * j + 6]
    return override, cross, n
