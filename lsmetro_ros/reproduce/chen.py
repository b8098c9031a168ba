"""Chen et al. reproduced: lengths AB...AF scanner-only vs combined, and the eq. 16 budget.

Procedure per seed (``chen-lengths``: nests A...F and reference nests 101... on a wall, a
FARO Xi measuring every nest 3 times, the handheld MAXscan scanning the wall from 7
overlapping stations):

1. every ball (1.5 in) fitted in every scan (RLSHS §3.2 chain, core/sphere_fit.py);
   the balls are identified with the true scanner pose of the simulation (the operator's
   knowledge of which nest is which - not used in any estimate);
2. **scanner only** (Chen §3.2, the reference): the MAXscan alone, one continuous scan along
   the wall that positions its frames on the RRTs pasted on the wall (sim/selfpos.py: every
   frame fitted onto the target model built by the frames before it, so the error grows
   along the chain, Fig. 6 and 10(a)); each ball's points placed by the frames that
   acquired them;
3. **combined, paper's method** (Chen §2.3-2.4): every station a scan of its own (its own
   self-positioning over the station's 0.7 m, so a short chain), mapped into the tracker frame
   by Chen's 7-parameter similarity (improved Gauss-Newton, eq. 1-7) on the reference
   nests the tracker measured; a nest seen from several stations averaged;
4. **combined, lsmetro**: each station by the covariance-weighted rigid registration (errors
   in both point sets, core/registration.weighted_rigid), views fused with covariance weights
   (Chen eq. 12-14), the predicted sigma of each length from first-order propagation;
5. lengths A-B ... A-F against the standard values (Chen Table 1); per length the mean |error|
   over seeds (the paper repeats 10 times).

The error budget (eq. 16-18): Delta_w = the tracker's ADM spec at 0.560 m (eq. 17, from the
instrument file), Delta_s = the scanner's accuracy spec (eq. 18), Delta_p = 0, Delta_T =
the transformation error measured here (the paper neglects it), Delta_R = the paper's NURBS
reconstruction error 0.0816 mm (not simulated: no surface reconstruction here).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from lsmetro_ros.core import verify as vf
from lsmetro_ros.core.se3 import transform_points
from lsmetro_ros.errors import DegenerateError
from lsmetro_ros.io import topics as tp
from lsmetro_ros.verify import common as cm

PAPER = 'Chen'
LENGTHS = {'AB': (1, 2, 127.7948), 'AC': (1, 3, 329.9191), 'AD': (1, 4, 487.4985),
           'AE': (1, 5, 1015.1636), 'AF': (1, 6, 2211.4268)}
BUDGET_PAPER_MM = 0.0963
DELTA_R_PAPER_M = 0.0816e-3


def _scans(events) -> tuple[dict, dict]:
    """``({scan_id: T_world_scanner true}, {scan_id: xyz (N, 3) scanner frame, m})``."""
    truth = {int(e.payload['scan_id']): np.asarray(e.payload['T']) for e in events
             if e.topic == '/sim/truth/scanner_pose'}
    clouds = {}
    for e in events:
        if e.topic == tp.SCANNER_POINTS:
            c = e.payload['cloud']
            clouds[int(e.payload['scan_id'])] = np.stack([c['x'], c['y'], c['z']],
                                                         axis=1).astype(np.float64)
    return truth, clouds


def _fits_per_scan(cell, events, *, radius, sigma, gate_m=0.01):
    """``{scan_id: {nest id: (centre_scanner, cov, inlier points (N, 3) scanner frame)}}``,
    labelled by the true scanner pose."""
    from lsmetro_ros.core.sphere_fit import fit_spheres

    truth_pose, clouds = _scans(events)
    nests = {i: np.asarray(r['xyz']) for i, r in cell.targets.items()
             if r['type'] == 'nest' and r.get('scan_ball')}
    ids = np.array(sorted(nests))
    P = np.array([nests[i] for i in ids])
    out = {}
    for sid, xyz in clouds.items():
        try:
            fits = fit_spheres(xyz, nominal_radius=radius, known_radius=True, sigma=sigma,
                               seed=sid)
        except DegenerateError:
            fits = []
        got = {}
        for f in fits:
            w = transform_points(truth_pose[sid], f.centre[None])[0]
            d = np.linalg.norm(P - w, axis=1)
            j = int(np.argmin(d))
            if d[j] <= gate_m and int(ids[j]) not in got:
                got[int(ids[j])] = (np.asarray(f.centre), np.asarray(f.cov_centre),
                                    xyz[f.inliers])
        out[sid] = got
    return out


# ------------------------------------------------------------------ self-positioning

def _artifact_T(cell, name: str) -> np.ndarray:
    return cell.scenario.artifact(name).T_world_artifact


def _rrts(cell) -> np.ndarray:
    """(M, 3) world positions of the RRTs of ``options.rrt`` (a grid or circles)."""
    from lsmetro_ros.sim.selfpos import grid_targets

    o = cell.scenario.options['rrt']
    T = _artifact_T(cell, o['artifact'])
    if 'grid' in o:
        g = o['grid']
        return grid_targets(T, g['x'], g['y'], float(g['spacing_m']))
    pts = []
    for c in o['circles']:
        r = float(c['radius_m'])
        n = int(np.ceil(2 * np.pi * r / float(c['spacing_m'])))
        a = 2 * np.pi * np.arange(n) / n
        pts.append(np.stack([r * np.cos(a), r * np.sin(a), np.zeros(n)], axis=1))
    return transform_points(T, np.vstack(pts))


def _sweep(cell, lo: float, hi: float, step_m: float) -> np.ndarray:
    """(F, 4, 4) true frame poses along ``options.sweep`` between ``lo`` and ``hi`` (line: m
    along the artifact's x; arc: degrees), one frame per ``step_m`` of footprint travel."""
    from lsmetro_ros.sim.scene import orthonormal_frame

    o = cell.scenario.options['sweep']
    T_art = _artifact_T(cell, o['artifact'])
    frames = []
    if 'line' in o:
        y = float(o['line'].get('y', 0.0))
        for x in np.arange(lo, hi + 1e-9, step_m):
            T = np.eye(4)
            T[:3, 3] = [x, y, 0.0]
            frames.append(T_art @ T)
    else:
        r, z = float(o['arc']['radius_m']), float(o['arc'].get('z_m', 0.0))
        n = max(int(np.ceil(np.deg2rad(hi - lo) * r / step_m)), 1)
        for a in np.deg2rad(np.linspace(lo, hi, n + 1)):
            radial = np.array([np.cos(a), np.sin(a), 0.0])
            T = np.eye(4)
            T[:3, :3] = orthonormal_frame(-radial + np.array([0, 0, 1.0]),
                                          np.array([-np.sin(a), np.cos(a), 0.0]))
            T[:3, 3] = r * radial + [0.0, 0.0, z]
            frames.append(T_art @ T)
    return np.array(frames)


def _station_coordinate(cell, T_world_scanner) -> float:
    """Where along the sweep a station looks (line: m; arc: degrees in [0, 360))."""
    o = cell.scenario.options['sweep']
    p = transform_points(np.linalg.inv(_artifact_T(cell, o['artifact'])),
                         np.asarray(T_world_scanner)[:3, 3][None])[0]
    if 'line' in o:
        return float(p[0])
    return float(np.rad2deg(np.arctan2(p[1], p[0])) % 360.0)


class SelfPositioned:
    """The MAXscan's own registration of one run (:mod:`lsmetro_ros.sim.selfpos`).

    ``model(points_world)``: where the one continuous scan over the whole sweep (scanner
    only) puts points; ``local(sid, points_scanner)``: station ``sid`` scanned on its own
    (its sweep over the station's footprint), in that station's scanner frame.
    """

    def __init__(self, cell, truth_pose: dict, rng, *, sigma_scale: float = 1.0):
        from lsmetro_ros.sim import selfpos as sp

        self.sp = sp
        self.par = sp.SelfPositioning.from_instrument(
            cell.scenario.instruments['scanner'], sigma_scale=sigma_scale)
        o = cell.scenario.options['sweep']
        rrt = _rrts(cell)
        step = self.par.frame_step_m
        if 'line' in o:
            lo, hi = (float(v) for v in o['line']['x'])
            half = float(o['station_half_width_m'])
        else:
            lo, hi = (float(v) for v in o['arc']['deg'])
            half = float(o['station_half_width_deg'])
        self.frames = _sweep(cell, lo, hi, step)
        self.E = sp.error_transforms(sp.track(self.frames, rrt, rng, self.par), self.frames)
        self.truth = truth_pose
        self.station = {}
        for sid in sorted(truth_pose):
            c = _station_coordinate(cell, truth_pose[sid])
            if 'line' in o:   # a station's own scan starts and ends on the RRTs as well
                fr = _sweep(cell, max(c - half, lo), min(c + half, hi), step)
            else:
                fr = _sweep(cell, c - half, c + half, step)
            self.station[sid] = (fr, sp.error_transforms(sp.track(fr, rrt, rng, self.par), fr))

    def model(self, points_world) -> np.ndarray:
        """World points as the self-positioned scanner measures them (its drift applied)."""
        return self.sp.distort(points_world, self.frames, self.E)

    def local(self, sid: int, points_scanner) -> np.ndarray:
        """Scan ``sid``'s points with its station's self-positioning error (scanner frame)."""
        T = self.truth[sid]
        fr, E = self.station[sid]
        w = self.sp.distort(transform_points(T, np.asarray(points_scanner).reshape(-1, 3)),
                            fr, E)
        return transform_points(np.linalg.inv(T), w)


def _tracker_points(events):
    """``{target id: (mean xyz (3,), cov (3, 3) of the mean)}`` of the tracker survey."""
    rows = cm.tracker_rows(events)
    out = {}
    for tid in np.unique(rows['target_id']):
        m = rows['target_id'] == tid
        x = np.stack([rows['x'][m], rows['y'][m], rows['z'][m]], axis=1)
        C = np.zeros((m.sum(), 3, 3))
        for a, b in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)):
            key = 'cov_' + 'xyz'[a] + 'xyz'[b]
            C[:, a, b] = C[:, b, a] = rows[key][m]
        from lsmetro_ros.core.fusion import fuse_points
        out[int(tid)] = fuse_points(x, C)
    return out


def _lengths(coords: dict) -> dict[str, float]:
    return {n: float(np.linalg.norm(coords[a] - coords[b])) for n, (a, b, _) in LENGTHS.items()
            if a in coords and b in coords}


def _placed_centre(c_world, pts_world, place) -> np.ndarray:
    """Where a ball's centre lands when each of its points is placed by ``place`` (the frame
    that acquired it): the known-radius sphere fit linearised in the small displacements
    ``delta_i = place(p_i) - p_i``, ``dc = (sum n n^T)^-1 sum n (n . delta)``."""
    d = place(pts_world) - pts_world
    n = pts_world - c_world
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return c_world + np.linalg.solve(n.T @ n, n.T @ np.einsum('ij,ij->i', n, d))


def scanner_only(fits: dict, spos: SelfPositioned) -> dict[int, np.ndarray]:
    """Nest coordinates of the scanner alone: every ball placed by the continuous scan's
    self-positioning (its model frame), a ball seen from several stations averaged."""
    seen: dict[int, list] = {}
    for sid, f in fits.items():
        T = spos.truth[sid]
        for i, (c, _, pts) in f.items():
            seen.setdefault(i, []).append(_placed_centre(
                transform_points(T, c[None])[0], transform_points(T, pts), spos.model))
    return {i: np.mean(v, axis=0) for i, v in seen.items()}


def local_fits(fits: dict, spos: SelfPositioned) -> dict:
    """``{sid: {id: (centre, cov)}}``: the balls as each station scanned on its own places
    them (its scanner frame)."""
    out = {}
    for sid, f in fits.items():
        T = spos.truth[sid]
        fr, E = spos.station[sid]

        def place(w, fr=fr, E=E):
            return spos.sp.distort(w, fr, E)
        out[sid] = {i: (transform_points(np.linalg.inv(T), _placed_centre(
            transform_points(T, c[None])[0], transform_points(T, pts), place)[None])[0], C)
            for i, (c, C, pts) in f.items()}
    return out


def station_maps(fits: dict, tracker: dict, *, method: str, ref_ids) -> dict:
    """Per station ``(map points_local -> tracker frame, T (4, 4) or None, Registration or
    None, residuals (N, 3))`` from its reference nests (>= 3), by Chen's 7-parameter
    similarity (``chen``) or the weighted rigid registration (``lsmetro``)."""
    from lsmetro_ros.core.registration import weighted_rigid
    from lsmetro_ros.core.similarity import chen_similarity

    out = {}
    for sid in sorted(fits):
        f = fits[sid]
        refs = [i for i in sorted(f) if i in ref_ids and i in tracker]
        if len(refs) < 3:
            continue
        pl = np.array([f[i][0] for i in refs])
        pw = np.array([tracker[i][0] for i in refs])
        if method == 'chen':
            r = chen_similarity(pl, pw, start='umeyama')
            out[sid] = ((lambda p, r=r: r.scale * np.asarray(p) @ r.R.T + r.t), None,
                        pw - (r.scale * pl @ r.R.T + r.t))
        else:
            r = weighted_rigid(pl, pw, cov_b=np.array([f[i][1] for i in refs]),
                               cov_a=np.array([tracker[i][1] for i in refs]))
            out[sid] = ((lambda p, T=r.T_a_b: transform_points(T, np.asarray(p))), r,
                        r.residuals_a)
    return out


def combined(fits: dict, tracker: dict, *, method: str, ref_ids) -> tuple[dict, dict, float]:
    """Nest coordinates in the tracker frame via the reference nests of each station.

    method ``chen`` (7-parameter similarity, views averaged) or ``lsmetro`` (weighted rigid,
    views fused).  Returns ``(coords {id: (3,)}, cov {id: (3, 3)} or {}, transformation RMS
    error at the reference nests (m))``.
    """
    from lsmetro_ros.core.fusion import fuse_points
    from lsmetro_ros.core.se3 import point_covariance_from_pose

    views: dict[int, list] = {}
    resid = []
    for sid, (fmap, reg, res) in station_maps(fits, tracker, method=method,
                                              ref_ids=ref_ids).items():
        for i, (c, C) in fits[sid].items():
            if reg is None:
                views.setdefault(i, []).append((fmap(c[None])[0], None))
            else:
                Cw = point_covariance_from_pose(reg.T_a_b, reg.cov, c[None], C)[0]
                views.setdefault(i, []).append((fmap(c[None])[0], Cw))
        resid.append(res)
    coords, covs = {}, {}
    for i, v in views.items():
        if method == 'chen':
            coords[i] = np.mean([x for x, _ in v], axis=0)
        else:
            coords[i], covs[i] = fuse_points(np.array([x for x, _ in v]),
                                             np.array([c for _, c in v]))
    rms = float(np.sqrt(np.mean(np.concatenate(resid) ** 2) * 3)) if resid else float('nan')
    return coords, covs, rms


def _selfpos_rng(seed: int) -> np.random.Generator:
    """The self-positioning noise stream of a seed (its own: a what-if on the target noise
    reuses the same draws, scaled)."""
    return np.random.default_rng([int(seed), 6021])


def run_seed(seed: int, cfg: dict, *, quick: bool = False, noise_scale: float = 1.0,
             selfpos_scale: float = 1.0, fits: dict | None = None, say=None
             ) -> dict[str, Any]:
    """One repetition: lengths by the three ways, transformation errors, predicted sigmas.

    quick : the first 3 of the 7 scanner stations (AB, AC, AD, AE).

    noise_scale / selfpos_scale : what-ifs: the tracker's noise, the scanner's RRT
    observation noise (self-positioning) times this.

    fits : the ball fits of a previous run of the same seed (``out['fits']``): the scans do
    not depend on the tracker or self-positioning noise, so a what-if can reuse them.
    """
    from lsmetro_ros.sim.cell import Cell

    say = say or (lambda m: None)
    c = cfg.get('lengths', {})
    grid = c.get('grid_spacing_m_quick' if quick else 'grid_spacing_m')
    scen = cm.reduced_scenario('chen-lengths', stations=3) if quick else 'chen-lengths'
    cell = Cell(scen, seed=seed, grid_spacing_m=grid, tracker_noise_scale=noise_scale)
    events = cell.events() if fits is None else cell.events('tracker') + cell.events('truth')
    radius = float(c.get('ball_diameter_mm', 38.1)) * 5e-4
    if fits is None:
        fits = _fits_per_scan(cell, events, radius=radius,
                              sigma=float(c.get('scanner_sigma_mm', 0.025)) * 1e-3)
    say(f'seed {seed}: {sum(len(v) for v in fits.values())} ball views in {len(fits)} stations')
    truth_pose, _ = _scans([e for e in events if e.topic == '/sim/truth/scanner_pose'])
    spos = SelfPositioned(cell, truth_pose, _selfpos_rng(seed), sigma_scale=selfpos_scale)
    tracker = _tracker_points(events)
    refs = {i for i, r in cell.targets.items() if r['artifact'] == 'references'}
    out: dict[str, Any] = {'seed': seed}
    out['scanner_only'] = _lengths(scanner_only(fits, spos))
    lf = local_fits(fits, spos)
    cc, _, rms_c = combined(lf, tracker, method='chen', ref_ids=refs)
    cl, covl, rms_l = combined(lf, tracker, method='lsmetro', ref_ids=refs)
    out['chen'], out['lsmetro'] = _lengths(cc), _lengths(cl)
    true = {i: np.asarray(cell.targets[i]['xyz']) for i in range(1, 7)}
    out['delta_T'] = {'chen': float(np.sqrt(np.mean([np.sum((cc[i] - true[i]) ** 2)
                                                     for i in true if i in cc]))),
                      'lsmetro': float(np.sqrt(np.mean([np.sum((cl[i] - true[i]) ** 2)
                                                        for i in true if i in cl])))}
    out['registration_rms'] = {'chen': rms_c, 'lsmetro': rms_l}
    sig = {}
    for n, (a, b, _) in LENGTHS.items():
        if a in cl and b in cl:
            C = np.zeros((6, 6))
            C[:3, :3], C[3:, 3:] = covl[a], covl[b]
            sig[n] = vf.distance_sigma(cl[a], cl[b], C)[1]
    out['sigma_lsmetro'] = sig
    out['true'] = _lengths(true)
    out['fits'] = fits
    return out


# ------------------------------------------------------------------ the ring gauge (§4)

def _bore_mask(cell, points_world, *, crop_m: float) -> np.ndarray:
    """(N,) bool: the bore points of a globalized cloud, within ``crop_m`` of the nominal bore
    surface and 5 mm clear of its two edges (the operator's crop on the nominal ring)."""
    o = cell.scenario.options['ring']
    T = _artifact_T(cell, o['artifact'])
    q = transform_points(np.linalg.inv(T), points_world)
    rho = np.hypot(q[:, 0], q[:, 1])
    r0 = float(o['diameter_mm']) * 5e-4
    h = float(o['height_m'])
    return (np.abs(rho - r0) < crop_m) & (q[:, 2] < -0.005) & (q[:, 2] > -h + 0.005)


def _bore_points(cell, points_world, *, crop_m: float) -> np.ndarray:
    return points_world[_bore_mask(cell, points_world, crop_m=crop_m)]


def _fit_bore(cell, points_world):
    """The cylinder fit and its radial deviation profile: (180,) median residual (m) per 2 deg
    of azimuth about the fitted axis (NaN where a bin is empty)."""
    from lsmetro_ros.core.cylinder_fit import fit_cylinder

    o = cell.scenario.options['ring']
    T = _artifact_T(cell, o['artifact'])
    f = fit_cylinder(points_world, axis0=T[:3, 2], centre0=T[:3, 3],
                     radius0=float(o['diameter_mm']) * 5e-4)
    q = (points_world[f.inliers] - f.centre) @ T[:3, :3]
    az = np.rad2deg(np.arctan2(q[:, 1], q[:, 0])) % 360.0
    b = np.minimum((az // 2).astype(int), 179)
    prof = np.full(180, np.nan)
    res = f.residuals[f.inliers]
    for k in np.unique(b):
        prof[k] = np.median(res[b == k])
    return f, prof


def ring_seed(seed: int, cfg: dict, *, quick: bool = False, noise_scale: float = 1.0,
              selfpos_scale: float = 1.0, scenario='chen-ring', cache: dict | None = None,
              say=None) -> dict[str, Any]:
    """One repetition of the ring gauge: the bore diameter scanner only and combined.

    Scanner only: the bore points of all stations placed by one continuous scan's
    self-positioning around the ring; combined: each station's points (its own
    self-positioned scan) mapped into the tracker frame by its reference nests (Chen's
    similarity, or the weighted rigid registration for lsmetro); then one cylinder fitted to
    the bore points (core/cylinder_fit.py).  quick: 3 of the 6 stations (half the bore).

    cache : ``out['cache']`` of a previous run of the same seed (the scans and ball fits; a
    what-if on the tracker or self-positioning noise reuses them).
    """
    from lsmetro_ros.sim.cell import Cell

    say = say or (lambda m: None)
    c = cfg.get('ring', {})
    grid = c.get('grid_spacing_m_quick' if quick else 'grid_spacing_m')
    scen = cm.reduced_scenario(scenario, stations=3) if quick else scenario
    cell = Cell(scen, seed=seed, grid_spacing_m=grid, tracker_noise_scale=noise_scale)
    events = cell.events() if cache is None else cell.events('tracker')
    if cache is None:
        truth_pose, clouds = _scans(events)
        lc = cfg.get('lengths', {})
        fits = _fits_per_scan(cell, events,
                              radius=float(lc.get('ball_diameter_mm', 38.1)) * 5e-4,
                              sigma=float(lc.get('scanner_sigma_mm', 0.025)) * 1e-3)
        crop = float(c.get('crop_mm', 3.0)) * 1e-3
        # the bore region, cropped once with the true pose (the crop, a few mm, is far wider
        # than any registration error; the final crop below is on the estimated points)
        bore = {sid: xyz[_bore_mask(cell, transform_points(truth_pose[sid], xyz),
                                    crop_m=2 * crop)] for sid, xyz in clouds.items()}
        cache = {'truth_pose': truth_pose, 'fits': fits, 'bore': bore}
    truth_pose, fits, bore = cache['truth_pose'], cache['fits'], cache['bore']
    say(f'ring seed {seed}: {sum(len(v) for v in bore.values())} bore points, '
        f'{sum(len(v) for v in fits.values())} ball views in {len(fits)} stations')
    crop = float(c.get('crop_mm', 3.0)) * 1e-3
    spos = SelfPositioned(cell, truth_pose, _selfpos_rng(seed), sigma_scale=selfpos_scale)
    d_true = float(cell.scenario.options['ring']['diameter_mm']) * 1e-3
    out: dict[str, Any] = {'seed': seed, 'true_diameter': d_true}
    pts = np.vstack([spos.model(transform_points(truth_pose[s], bore[s])) for s in bore])
    f, prof = _fit_bore(cell, _bore_points(cell, pts, crop_m=crop))
    out['scanner_only'] = {'diameter': f.diameter, 'roundness': f.roundness,
                           'n': f.n_inliers, 'profile': prof}
    tracker = _tracker_points(events)
    refs = {i for i, r in cell.targets.items() if r['artifact'] == 'references'}
    lf = local_fits(fits, spos)
    for m in ('chen', 'lsmetro'):
        maps = station_maps(lf, tracker, method=m, ref_ids=refs)
        pts = np.vstack([maps[s][0](spos.local(s, bore[s])) for s in bore if s in maps])
        f, prof = _fit_bore(cell, _bore_points(cell, pts, crop_m=crop))
        out[m] = {'diameter': f.diameter, 'roundness': f.roundness, 'n': f.n_inliers,
                  'sigma_fit': 2 * f.sigma_radius, 'stations': len(maps), 'profile': prof}
    out['cache'] = cache
    return out


def rows_from_runs(runs, cfg: dict, ring_runs=None) -> list[cm.Row]:
    """The Chen report's rows (lengths, ring gauge, eq. 16 budget) from the seeds' runs."""
    rows = []
    for n, (_, _, std_mm) in LENGTHS.items():
        ref = std_mm * 1e-3
        so = [abs(r['scanner_only'][n] - ref) * 1e3 for r in runs if n in r['scanner_only']]
        ch = [abs(r['chen'][n] - ref) * 1e3 for r in runs if n in r['chen']]
        ls = [abs(r['lsmetro'][n] - ref) * 1e3 for r in runs if n in r['lsmetro']]
        sg = [r['sigma_lsmetro'][n] * 1e3 * np.sqrt(2 / np.pi) for r in runs
              if n in r['sigma_lsmetro']]
        if not (so or ch or ls):
            for how in ('scanner only', 'combined'):
                rows.append(cm.missing(PAPER, f'Length {n} ({std_mm} mm) mean |error|, {how}',
                                       None, 'both nests not scanned in this run (reduced '
                                       'plan)'))
            continue
        rows.append(cm.Row(PAPER, f'Length {n} ({std_mm} mm) mean |error|, scanner only', None,
                           cm.seed_stats(so)['mean'], None, None,
                           note='paper: Fig. 6 / 10(a) (plotted, no numbers in the text); '
                                'paper_method column: the MAXscan alone, its frames '
                                'self-positioned on the RRTs (sim/selfpos.py)',
                           detail={'seeds': len(runs), 'std': cm.seed_stats(so)['std']}))
        rows.append(cm.Row(PAPER, f'Length {n} ({std_mm} mm) mean |error|, combined', None,
                           cm.seed_stats(ch)['mean'], cm.seed_stats(ls)['mean'],
                           cm.seed_stats(sg)['mean'],
                           note='paper: Fig. 8-10(b) (plotted); CRLB column: expected |error| '
                                'at the predicted sigma (ball fits + tracker; the self-'
                                'positioning within a station is not in it)',
                           detail={'seeds': len(runs)}))
    c = cfg.get('lengths', {})
    dw = vf.tracker_adm_error(0.560, a_m=float(c.get('adm_const_um', 10.0)) * 1e-6,
                              b_m_per_m=float(c.get('adm_per_m_um', 1.1)) * 1e-6)
    ds = float(c.get('scanner_accuracy_mm', 0.05)) * 1e-3
    vals = {}
    for m in ('chen', 'lsmetro'):
        dT = float(np.mean([r['delta_T'][m] for r in runs]))
        vals[m] = vf.chen_error_budget(delta_w=dw, delta_s=ds, delta_T=dT,
                                       delta_R=DELTA_R_PAPER_M)
    rows.append(cm.Row(PAPER, 'Eq. 16 total error budget (gear rim)', BUDGET_PAPER_MM,
                       vals['chen']['total'] * 1e3, vals['lsmetro']['total'] * 1e3, None,
                       note='Delta_T measured here (RMS nest error of the combined method); '
                            'Delta_R = the paper\'s 0.0816 mm (NURBS not simulated)',
                       detail={k: {kk: vv * 1e3 for kk, vv in v.items()} for k, v in
                               vals.items()}))
    rows.append(cm.Row(PAPER, 'Eq. 16 term Delta_T (transformation error, measured)', None,
                       vals['chen']['delta_T'] * 1e3, vals['lsmetro']['delta_T'] * 1e3, None,
                       note='the paper neglects it (after fusion)'))
    rows.extend(ring_rows(ring_runs or []))
    return rows


RING_METRIC = 'Ring gauge 500.125 mm diameter mean |error|'


def ring_rows(ring_runs) -> list[cm.Row]:
    """The ring gauge rows (Chen §4, Fig. 12: plotted, no numbers in the text)."""
    if not ring_runs:
        return [cm.missing(PAPER, f'{RING_METRIC}, {how}', None, 'ring gauge not run')
                for how in ('scanner only', 'combined')]
    e = {m: [abs(r[m]['diameter'] - r['true_diameter']) * 1e3 for r in ring_runs]
         for m in ('scanner_only', 'chen', 'lsmetro')}
    # form error seen in the bore: peak-to-valley of the median radial deviation per 2 deg
    # (the raw points' peak-to-valley, ``roundness``, is dominated by the point noise)
    rnd = {m: cm.seed_stats([float(np.nanmax(r[m]['profile']) - np.nanmin(r[m]['profile']))
                             * 1e3 for r in ring_runs])['mean'] for m in e}
    n = len(ring_runs)
    return [
        cm.Row(PAPER, f'{RING_METRIC}, scanner only', None, cm.seed_stats(e['scanner_only'])
               ['mean'], None, None,
               note='paper: Fig. 12 (plotted, no numbers in the text); bore diameter of a '
                    'cylinder fitted to the bore points, the MAXscan self-positioned around '
                    'the ring',
               detail={'seeds': n, 'std': cm.seed_stats(e['scanner_only'])['std'],
                       'form_pv_mm': rnd['scanner_only']}),
        cm.Row(PAPER, f'{RING_METRIC}, combined', None, cm.seed_stats(e['chen'])['mean'],
               cm.seed_stats(e['lsmetro'])['mean'], None,
               note='paper: Fig. 12 (plotted); each station tied to the tracker by its '
                    'reference nests (paper: 7-parameter similarity; lsmetro: weighted rigid), '
                    'one cylinder fitted to all bore points',
               detail={'seeds': n, 'std_chen': cm.seed_stats(e['chen'])['std'],
                       'std_lsmetro': cm.seed_stats(e['lsmetro'])['std'],
                       'form_pv_mm': {k: rnd[k] for k in ('chen', 'lsmetro')}}),
    ]


def reproduce(out_dir, *, seeds: int = 5, quick: bool = False, config: str = 'chen',
              first_seed: int = 1, noise_scale: float = 1.0, selfpos_scale: float = 1.0,
              say=None, force: bool = False):
    """Run the Chen reproduction (lengths and ring gauge) and write the report; returns
    ``(rows, runs, ring_runs)``."""
    from lsmetro_ros.report import figures as fg
    from lsmetro_ros.report.writer import write_report

    cfg = cm.load_config(config)
    seed_list = list(range(first_seed, first_seed + seeds))
    runs = [run_seed(s, cfg, quick=quick, noise_scale=noise_scale,
                     selfpos_scale=selfpos_scale, say=say) for s in seed_list]
    ring_runs = [ring_seed(s, cfg, quick=quick, noise_scale=noise_scale,
                           selfpos_scale=selfpos_scale, say=say) for s in seed_list]
    rows = rows_from_runs(runs, cfg, ring_runs)
    methods = (('scanner_only', 'scanner only (self-positioning)'),
               ('chen', "combined, Chen's method"), ('lsmetro', 'combined, lsmetro'))

    def figures(d):
        plt = fg._plt()
        names = list(LENGTHS)
        series = {}
        for m, lab in methods:
            series[lab] = [float(np.mean([abs(r[m][n] - LENGTHS[n][2] * 1e-3) for r in runs
                                          if n in r[m]])) * 1e3 if any(n in r[m] for r in runs)
                           else None for n in names]
        fg.bars(d / 'lengths.png', names, series, ylabel='mean |error| (mm)',
                title='Chen: length errors, scanner only vs combined')
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        L = [LENGTHS[n][2] for n in names]
        for lab, v in series.items():
            ok = [i for i, x in enumerate(v) if x is not None]
            ax.plot([L[i] for i in ok], [v[i] * 1e3 for i in ok], 'o-', label=lab)
        ax.set_xlabel('standard length (mm)')
        ax.set_ylabel('mean |error| over seeds (um)')
        ax.set_title('Length error against length (Chen Fig. 6, 10)')
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(d / 'length_growth.png', dpi=110)
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        az = np.arange(180) * 2.0 + 1.0
        for m, lab in methods:
            ax.plot(az, ring_runs[0][m]['profile'] * 1e6, label=lab, lw=1.2)
        ax.set_xlabel('azimuth about the fitted axis (deg)')
        ax.set_ylabel('radial deviation from the fitted cylinder (um)')
        ax.set_title(f'Ring gauge 500.125 mm bore, seed {seed_list[0]} (Chen Fig. 12)')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(d / 'ring_profile.png', dpi=110)
        plt.close(fig)
        e = {lab: [(r[m]['diameter'] - r['true_diameter']) * 1e3 for r in ring_runs]
             for m, lab in methods}
        fg.bars(d / 'ring.png', list(e), {'mean |error|': [float(np.mean(np.abs(v)))
                                                            for v in e.values()]},
                ylabel='mm', title='Ring gauge diameter: mean |error| over the seeds')
        return [('lengths.png', 'Mean absolute length errors over the seeds (Chen Fig. 9-10)'),
                ('length_growth.png', 'The same against the length: the scanner-only error '
                 'grows along the self-positioning chain'),
                ('ring.png', 'Ring gauge bore diameter, mean |error| over the seeds '
                 '(Chen Fig. 12)'),
                ('ring_profile.png', 'Radial deviations of the bore points (median per 2 deg) '
                 'from each fitted cylinder, first seed')]

    ring_doc = ring_seed.__doc__.split('\n\n')[1]
    write_report(out_dir, title='Chen et al. reproduced in simulation', rows=rows,
                 sections=[('Procedure', __doc__.split('\n\n', 1)[1]),
                           ('Ring gauge (chen-ring)', ring_doc)],
                 figures=figures, method='lsmetro reproduce chen',
                 command=cm.REPRODUCE_COMMAND, force=force,
                 extra={'paper': PAPER, 'seeds': seed_list,
                        'runs': cm._plain([{k: v for k, v in r.items() if k != 'fits'}
                                           for r in runs]),
                        'ring_runs': cm._plain([
                            {k: ({kk: vv for kk, vv in v.items() if kk != 'profile'}
                                 if isinstance(v, dict) else v)
                             for k, v in r.items() if k != 'cache'} for r in ring_runs])})
    return rows, runs, ring_runs


def lengths_test(*, bag=None, scenario='chen-lengths', seed: int = 1, config: str = 'chen',
                 mpe_limit_mm: float | None = None, progress=None) -> dict[str, Any]:
    """``lsmetro verify lengths``: every combined (lsmetro) length error and the combined ring
    gauge diameter error <= the MPE.  ``--scenario chen-lengths`` (default) runs both,
    ``chen-ring`` the ring gauge only."""
    from lsmetro_ros.errors import InputError

    if bag is not None or scenario not in (None, 'chen-lengths', 'chen-ring'):
        raise InputError('--bag/--scenario', 'the built-in chen-lengths or chen-ring run in '
                         'memory (this test simulates its own run)', bag or scenario)
    cfg = cm.load_config(config)
    lim = float(mpe_limit_mm if mpe_limit_mm is not None else
                cfg.get('lengths', {}).get('mpe_limit_mm', 0.1))
    lim_ring = float(mpe_limit_mm if mpe_limit_mm is not None else
                     cfg.get('ring', {}).get('mpe_limit_mm', 0.1))
    results: dict[str, Any] = {}
    ok = True
    crit = []
    if scenario != 'chen-ring':
        r = run_seed(seed, cfg, say=progress)
        errs = {n: (r['lsmetro'][n] - LENGTHS[n][2] * 1e-3) * 1e3 for n in LENGTHS
                if n in r['lsmetro']}
        so = {n: (r['scanner_only'][n] - LENGTHS[n][2] * 1e-3) * 1e3 for n in LENGTHS
              if n in r['scanner_only']}
        ok = bool(errs) and all(abs(e) <= lim for e in errs.values())
        crit.append(f'every combined-method length error <= {lim:.3f} mm')
        results.update({'mpe_mm': max(abs(e) for e in errs.values()) if errs else None,
                        'combined_error_mm': errs, 'scanner_only_error_mm': so,
                        'sigma_mm': {k: v * 1e3 for k, v in r['sigma_lsmetro'].items()}})
    g = ring_seed(seed, cfg, say=progress)
    ring = {m: (g[m]['diameter'] - g['true_diameter']) * 1e3
            for m in ('scanner_only', 'chen', 'lsmetro')}
    ok = ok and abs(ring['lsmetro']) <= lim_ring
    crit.append(f'combined ring gauge diameter error <= {lim_ring:.3f} mm')
    results.update({'ring_diameter_error_mm': ring['lsmetro'],
                    'ring_diameter_mm': g['lsmetro']['diameter'] * 1e3,
                    'ring_error_mm': ring,
                    'ring_roundness_mm': {m: g[m]['roundness'] * 1e3 for m in ring}})
    ring_proc = ring_seed.__doc__.split('\n\n')[1].split('  quick:')[0]
    procedure = ' '.join((__doc__.split('\n\n')[1] + ' Ring gauge (chen-ring): ' +
                          ring_proc).split())
    return {'test': 'lengths', 'procedure': procedure,
            'criterion': '; '.join(crit), 'passed': ok, 'results': results}
