"""Chen reproduction, the part the lengths and the ring gauge share: from a simulated run to
the ball fits of each scan, the MAXscan's self-positioning (scanner only, and each station
on its own), the tracker's nests, and each station's map into the tracker frame."""
from __future__ import annotations

import numpy as np

from lsmetro_ros.core.se3 import transform_points
from lsmetro_ros.errors import DegenerateError
from lsmetro_ros.io import topics as tp
from lsmetro_ros.verify import common as cm

#: the paper of every row
PAPER = 'Chen'


def scans(events) -> tuple[dict, dict]:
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


def fits_per_scan(cell, events, *, radius, sigma, gate_m=0.01):
    """``{scan_id: {nest id: (centre_scanner, cov, inlier points (N, 3) scanner frame)}}``,
    labelled by the true scanner pose."""
    from lsmetro_ros.core.sphere_fit import fit_spheres

    truth_pose, clouds = scans(events)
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

def artifact_T(cell, name: str) -> np.ndarray:
    """The true pose of the artifact ``name`` in ``world``."""
    return cell.scenario.artifact(name).T_world_artifact


def _rrts(cell) -> np.ndarray:
    """(M, 3) world positions of the RRTs of ``options.rrt`` (a grid or circles)."""
    from lsmetro_ros.sim.selfpos import grid_targets

    o = cell.scenario.options['rrt']
    T = artifact_T(cell, o['artifact'])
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
    T_art = artifact_T(cell, o['artifact'])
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
    p = transform_points(np.linalg.inv(artifact_T(cell, o['artifact'])),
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


# ------------------------------------------------------------------ tracker and station maps

def tracker_points(events):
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


def placed_centre(c_world, pts_world, place) -> np.ndarray:
    """Where a ball's centre lands when each of its points is placed by ``place`` (the frame
    that acquired it): the known-radius sphere fit linearised in the small displacements
    ``delta_i = place(p_i) - p_i``, ``dc = (sum n n^T)^-1 sum n (n . delta)``."""
    d = place(pts_world) - pts_world
    n = pts_world - c_world
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return c_world + np.linalg.solve(n.T @ n, n.T @ np.einsum('ij,ij->i', n, d))


def local_fits(fits: dict, spos: SelfPositioned) -> dict:
    """``{sid: {id: (centre, cov)}}``: the balls as each station scanned on its own places
    them (its scanner frame)."""
    out = {}
    for sid, f in fits.items():
        T = spos.truth[sid]
        fr, E = spos.station[sid]

        def place(w, fr=fr, E=E):
            return spos.sp.distort(w, fr, E)
        out[sid] = {i: (transform_points(np.linalg.inv(T), placed_centre(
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


def selfpos_rng(seed: int) -> np.random.Generator:
    """The self-positioning noise stream of a seed (its own: a what-if on the target noise
    reuses the same draws, scaled)."""
    return np.random.default_rng([int(seed), 6021])
