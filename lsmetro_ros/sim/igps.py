"""iGPS model: rotating-fan transmitters, receiver positions by least-squares intersection.

Each transmitter (pose ``T_igps_tx``, spin axis = its z) sweeps two fan planes tilted by
``+-fan_tilt_deg`` from the spin axis.  A receiver at azimuth ``a`` and elevation ``e``
(transmitter frame) is hit at spin angles ``theta_1,2 = a +- asin(tan(phi) tan(e))``
(the strobe gives the zero), so

    a = (theta_1 + theta_2) / 2,   e = atan(sin((theta_1 - theta_2) / 2) / tan(phi)).

The timing noise of each fan hit is ``noise.fan_angle_arcsec`` (1 sigma, read with the
file's ``coverage_k``); |tan(phi) tan(e)| < 1 bounds the elevation seen.  A receiver seen by
>= 2 transmitters (line of sight, range) is positioned by the linear least-squares ray
intersection refined by Gauss-Newton on the weighted azimuth/elevation residuals; its 3x3
covariance is ``(J^T W J)^-1``.  All receivers are measured at once at ``output_rate_hz``
(every epoch is one vectorised solve: no per-receiver Python loop).

Two error parts (both 1 sigma, read with the file's ``coverage_k``):

* ``noise.fan_angle_arcsec`` - the timing noise of each hit, new at every epoch (white: a
  dwell of N epochs averages it down by sqrt(N));
* ``noise.systematic_fan_angle_arcsec`` - a constant error of each fan's angle (its plane
  tilt and strobe-zero calibration), drawn once per transmitter and fan for a run (one iGPS
  installation) and the same at every epoch: it gives each place in the volume an error
  that no averaging removes and that varies smoothly across the volume.  A real iGPS's
  static error is of this kind: the iGPS paper's Table 1 is the error of *static*
  measurements (targets "measured with the iGPS and laser tracker simultaneously" at 10
  positions, §5.1), and its Table 2 STD (6.5 / 9.3 um over the board positions) bounds
  what is random per static measurement, so the Table 1 level (mean 47 um) must come from
  the constant part.  The constant part is tuned so that a static measurement at check
  points, after the best-fit alignment on the 4 monuments, matches Table 1
  (test/test_sim_igps.py; ``lsmetro reproduce igps``, Table 1 row).
"""
from __future__ import annotations

import numpy as np

from lsmetro_ros.core.se3 import invert, transform_points
from lsmetro_ros.io.schema import Reader as _Reader
from lsmetro_ros.sim import scene as sc
from lsmetro_ros.sim.instruments import InstrumentSpec, instrument_spec
from lsmetro_ros.sim.robot import s_to_ns
from lsmetro_ros.sim.tracker import ARCSEC, fit_pose, fit_pose_batch

RECEIVER_FIELDS = ([(n, 'f8') for n in ('x', 'y', 'z', 'cov_xx', 'cov_xy', 'cov_xz',
                                        'cov_yy', 'cov_yz', 'cov_zz')]
                   + [('receiver_id', 'u4'), ('sensor_id', 'u4')])


class Igps:
    """The iGPS: transmitters from the scenario's ``igps`` section, noise from the file."""

    def __init__(self, spec: InstrumentSpec | str, layout: dict):
        self.spec = spec = instrument_spec(spec, 'igps')
        rd = _Reader(spec.path)
        tx = rd.mapping(spec.params, 'transmitter')
        nz = rd.mapping(spec.params, 'noise')
        self.fan_tilt = np.deg2rad(rd.number(tx, 'transmitter.fan_tilt_deg', positive=True,
                                             max=60.0))
        self.max_range = rd.number(tx, 'transmitter.max_range_m', default=40.0, positive=True)
        self.min_range = rd.number(tx, 'transmitter.min_range_m', default=1.0, min=0.0)
        self.sigma_fan = rd.number(nz, 'noise.fan_angle_arcsec', positive=True, max=100.0) * \
            ARCSEC / spec.coverage_k
        self.sigma_sys = rd.number(nz, 'noise.systematic_fan_angle_arcsec', default=0.0,
                                   min=0.0, max=100.0) * ARCSEC / spec.coverage_k
        self.rate_hz = rd.number(spec.params, 'output_rate_hz', default=10.0, positive=True,
                                 max=100.0)
        self.transmitters = layout.get('transmitters', []) if layout else []
        self.T_igps_tx = np.array([T for _, T in self.transmitters]).reshape(-1, 4, 4)
        self.T_tx_igps = np.array([invert(T) for T in self.T_igps_tx]).reshape(-1, 4, 4)

    # ---- angles
    def _angles(self, points_igps):
        """(N, M) azimuth, elevation, range of N points from the M transmitters."""
        p = np.einsum('mij,nj->nmi', self.T_tx_igps[:, :3, :3], points_igps) + \
            self.T_tx_igps[None, :, :3, 3]
        rho = np.hypot(p[..., 0], p[..., 1])
        return np.arctan2(p[..., 1], p[..., 0]), np.arctan2(p[..., 2], rho), \
            np.linalg.norm(p, axis=-1)

    def draw_fan_bias(self, rng: np.random.Generator) -> np.ndarray:
        """The constant fan-angle errors of one installation: (M, 2) rad (fan 1, fan 2)."""
        return self.sigma_sys * rng.standard_normal((self.T_igps_tx.shape[0], 2))

    def measure(self, points_igps, rng: np.random.Generator, *, occluders=(),
                origin_world=None, T_world_igps=None, fan_bias=None):
        """Measure N receivers at their true positions ``points_igps`` (N, 3) m.

        ``fan_bias`` (M, 2) rad: the installation's constant fan-angle errors
        (:meth:`draw_fan_bias`); None = none (white timing noise only).
        Returns ``xyz`` (N, 3), ``cov`` (N, 3, 3) and ``ok`` (N,) bool (>= 2 transmitters).
        The covariance is that of the white part (one epoch's scatter); the constant part is
        the same at every epoch and is not in it.
        """
        P = np.asarray(points_igps, dtype=np.float64).reshape(-1, 3)
        n, m = P.shape[0], self.T_igps_tx.shape[0]
        az, el, r = self._angles(P)
        tp = np.tan(self.fan_tilt)
        arg = tp * np.tan(el)
        seen = (np.abs(arg) < 0.95) & (r >= self.min_range) & (r <= self.max_range)
        if len(occluders):
            for j in range(m):
                o = self.T_igps_tx[j, :3, 3]
                if T_world_igps is not None:
                    ow = transform_points(T_world_igps, o[None])[0]
                    pw = transform_points(T_world_igps, P)
                else:
                    ow, pw = o, P
                seen[:, j] &= sc.segment_clear(ow, pw, occluders, margin=0.01)
        half = np.arcsin(np.clip(arg, -0.999, 0.999))
        th1 = az + half + self.sigma_fan * rng.standard_normal((n, m))
        th2 = az - half + self.sigma_fan * rng.standard_normal((n, m))
        if fan_bias is not None:
            fb = np.asarray(fan_bias, dtype=np.float64).reshape(m, 2)
            th1 = th1 + fb[None, :, 0]
            th2 = th2 + fb[None, :, 1]
        az_m = 0.5 * (th1 + th2)
        d = 0.5 * (th1 - th2)
        el_m = np.arctan(np.sin(d) / tp)
        s_az = np.full((n, m), self.sigma_fan / np.sqrt(2))
        s_el = np.abs(np.cos(d) / tp / (1 + (np.sin(d) / tp) ** 2)) * self.sigma_fan / np.sqrt(2)
        ok = seen.sum(1) >= 2
        # linear LS ray intersection
        u_tx = np.stack([np.cos(el_m) * np.cos(az_m), np.cos(el_m) * np.sin(az_m),
                         np.sin(el_m)], axis=-1)                          # (n, m, 3) tx frame
        u = np.einsum('mij,nmj->nmi', self.T_igps_tx[:, :3, :3], u_tx)    # igps frame
        o = self.T_igps_tx[:, :3, 3]                                      # (m, 3)
        w = seen.astype(float)
        Pm = np.eye(3) - u[..., :, None] * u[..., None, :]                # (n, m, 3, 3)
        A = np.einsum('nm,nmij->nij', w, Pm)
        b = np.einsum('nmij,mj->nmi', Pm, o)
        b = np.einsum('nm,nmi->ni', w, b)
        A[~ok] = np.eye(3)
        x = np.linalg.solve(A, b[..., None])[..., 0]
        # Gauss-Newton on weighted angle residuals
        W_az, W_el = w / s_az ** 2, w / s_el ** 2
        for _ in range(3):
            J, res = self._jac(x)
            ra = np.angle(np.exp(1j * (az_m - res[0])))
            re = el_m - res[1]
            H = self._normal(W_az, J[0]) + self._normal(W_el, J[1])
            g = np.einsum('nmi,nm->ni', J[0], W_az * ra) + \
                np.einsum('nmi,nm->ni', J[1], W_el * re)
            H[~ok] = np.eye(3)
            x = x + np.linalg.solve(H, g[..., None])[..., 0]
        J, _ = self._jac(x)
        H = self._normal(W_az, J[0]) + self._normal(W_el, J[1])
        H[~ok] = np.eye(3)
        cov = np.linalg.inv(H)
        return x, 0.5 * (cov + np.transpose(cov, (0, 2, 1))), ok

    @staticmethod
    def _normal(W, J):
        """(n, 3, 3) sum over transmitters of W J^T J for (n, m) weights, (n, m, 3) rows."""
        return np.transpose(J, (0, 2, 1)) @ (W[..., None] * J)

    def _jac(self, x):
        """d(az, el)/dx (2, n, m, 3) in the igps frame and the predicted (az, el)."""
        p = np.einsum('mij,nj->nmi', self.T_tx_igps[:, :3, :3], x) + \
            self.T_tx_igps[None, :, :3, 3]
        px, py, pz = p[..., 0], p[..., 1], p[..., 2]
        rho2 = px ** 2 + py ** 2
        rho = np.sqrt(rho2)
        r2 = rho2 + pz ** 2
        daz = np.stack([-py / rho2, px / rho2, np.zeros_like(px)], axis=-1)
        del_ = np.stack([-px * pz / (r2 * rho), -py * pz / (r2 * rho), rho / r2], axis=-1)
        R = self.T_tx_igps[:, :3, :3]                                     # (m, 3, 3)
        Jaz = np.einsum('nmk,mkj->nmj', daz, R)
        Jel = np.einsum('nmk,mkj->nmj', del_, R)
        return (Jaz, Jel), (np.arctan2(py, px), np.arctan2(pz, rho))

    def fan_bias(self, cell) -> np.ndarray:
        """The constant fan errors of the cell's iGPS installation: drawn from the cell's seed
        on a stream of their own, so that every scenario run with the same seed (e.g. the
        calibration run and the verification runs of one site) sees the same installation."""
        seed = int(getattr(cell, 'seed', 0) or 0)
        return self.draw_fan_bias(np.random.default_rng([seed, 0x16b5]))

    # ---- events
    def events(self, cell, rng: np.random.Generator) -> list[tuple[int, str, dict]]:
        """/igps/receivers and /igps/sensor_pose at ``output_rate_hz`` over the run."""
        T_world_igps = cell.T_world['igps']
        T_igps_world = invert(T_world_igps)
        mon = [(i, r) for i, r in sorted(cell.targets.items()) if r.get('igps_receiver')]
        rig = sorted(cell.receivers_ics.items())
        ids = np.array([i for i, _ in mon] + [i for (i, _), _ in rig], dtype=np.uint32)
        sensors = np.array([0] * len(mon) + [s for (_, s), _ in rig], dtype=np.uint32)
        q_ics = np.array([x for _, x in rig]).reshape(-1, 3)
        mon_igps = transform_points(T_igps_world, np.array([r['xyz'] for _, r in mon])
                                    .reshape(-1, 3))
        out = []
        period = s_to_ns(1.0 / self.rate_hz)
        t0 = cell.motion.dwells[0].t_move0 if cell.motion else s_to_ns(1.0)
        times = list(range(t0, cell.duration_ns, period))
        n_mon, n_rig = len(mon), len(rig)
        per = n_mon + (n_rig if cell.motion is not None else 0)
        if per == 0:
            return out
        blocks = []
        for t in times:  # true receiver positions of every epoch, then one vectorised solve
            pts = [mon_igps]
            if n_rig and cell.motion is not None:
                pts.append(transform_points(T_igps_world @ cell.T_world_ics(t), q_ics))
            blocks.append(np.vstack(pts))
        X, C, OK = self.measure(np.vstack(blocks), rng, occluders=cell.occluders,
                                T_world_igps=T_world_igps, fan_bias=self.fan_bias(cell))
        OKr = OK.reshape(len(times), per)
        full = np.flatnonzero(OKr[:, n_mon:].all(1)) if n_rig else np.zeros(0, int)
        batch = {}
        if len(full):  # every rig receiver seen: one vectorised fit for all those epochs
            Xr = X.reshape(len(times), per, 3)[full, n_mon:]
            Cr = C.reshape(len(times), per, 3, 3)[full, n_mon:]
            Tb, Cb = fit_pose_batch(q_ics, Xr, Cr)
            batch = {int(k): (Tb[i], Cb[i]) for i, k in enumerate(full)}
        for k, t in enumerate(times):
            x, c, ok = (a[k * per:(k + 1) * per] for a in (X, C, OK))
            if not ok.any():
                continue
            sel = np.flatnonzero(ok)
            rows = {'x': x[sel, 0], 'y': x[sel, 1], 'z': x[sel, 2],
                    'cov_xx': c[sel, 0, 0], 'cov_xy': c[sel, 0, 1], 'cov_xz': c[sel, 0, 2],
                    'cov_yy': c[sel, 1, 1], 'cov_yz': c[sel, 1, 2], 'cov_zz': c[sel, 2, 2],
                    'receiver_id': ids[:per][sel], 'sensor_id': sensors[:per][sel],
                    'frame_id': 'igps'}
            out.append((t, '/igps/receivers', rows))
            rig_ok = ok[n_mon:]
            if rig_ok.sum() >= 3:
                j = np.flatnonzero(rig_ok)
                T, cov = batch[k] if k in batch else fit_pose(q_ics[j], x[n_mon + j],
                                                              c[n_mon + j])
                out.append((t, '/igps/sensor_pose', {'T': T, 'covariance': cov,
                                                     'frame_id': 'igps',
                                                     'child_frame_id': 'ics'}))
        return out


__all__ = ['Igps', 'RECEIVER_FIELDS']
