"""Accuracy against the simulated truth: sphere centres fitted in the global clouds agree with
the true centres within their propagated uncertainty, and a wrong calibration is caught.

The cell's events go through the globalizer's core exactly as the node runs it (serialised
clouds in, serialised world-frame clouds out, poses validated, interpolated and gated);
every output cloud that sees a sphere gets the RLSHS 3.2 fit (core/sphere_fit.fit_spheres,
known radius) in the world frame.  The centre's covariance is the fit's (scanner noise)
plus the first-order propagation of the pose chain (pose, calibration, field) at the
centre.  Normalised errors ``e^T C^-1 e`` are chi-square with 3 degrees of freedom if the
uncertainty is right: the test requires their sum over the K spheres to lie inside the
central 99.8 % interval of chi-square(3K) and no single one above the 99.99 % quantile.
A calibration off by 0.2 mm and 0.3 mrad (about 3 sigma of the pose noise at the sphere)
must fail that same check.
"""

import numpy as np
import pytest
from _synth import full_size
from scipy.stats import chi2

from lsmetro_ros.bench.globalizer import cloud_cdr
from lsmetro_ros.core import globalize as G
from lsmetro_ros.core.se3 import (
    invert,
    point_covariance_from_pose,
    pose_from_xi,
    q_xyzw_from_R,
    transform_points,
)
from lsmetro_ros.core.sphere_fit import fit_spheres

LEVEL = 0.998          # central interval of the sum
SINGLE = 0.9999        # quantile no single normalised error may exceed
WRONG = pose_from_xi([2e-4, 0.0, 0.0, 0.0, 3e-4, 0.0])


def _cells(name):
    from lsmetro_ros.sim.cell import Cell

    seeds = (0, 1, 2) if full_size() else (0,)
    grid = None if full_size() else 5e-4
    cells = []
    for s in seeds:
        cell = Cell(name, seed=s, grid_spacing_m=grid)
        cells.append((cell, cell.events()))
    return cells


def globalize_cell(cell, events, ext):
    """[(stamp_ns, xyz_world (N, 3), T_world_scanner, cov_world_scanner)], drop counters."""
    outs = []

    def emit(gc):
        h = G.parse_pointcloud2_cdr(gc.message)
        d = np.frombuffer(gc.message, np.uint8)[h.data_offset:h.data_offset + h.data_nbytes]
        xyz = np.ndarray((h.n_points, 3), '<f8', buffer=d, strides=(h.point_step, 8)).copy()
        outs.append((gc.stamp_ns, xyz, gc.T_world_scanner, gc.cov_world_scanner))

    core = G.Globalizer(ext, G.GlobalizerConfig(), emit=emit)
    for e in events:
        if e.topic in ('/tracker/ics_pose', '/igps/sensor_pose'):
            T = e.payload['T']
            core.add_pose(e.t_ns, e.payload['frame_id'], T[:3, 3], q_xyzw_from_R(T[:3, :3]),
                          e.payload['covariance'])
        elif e.topic == '/scanner/info':
            core.set_exposure(e.payload['stamp_ns'], e.payload['exposure_ns'])
        elif e.topic == '/scanner/points':
            core.add_cloud(bytes(cloud_cdr(e.payload['cloud'], stamp_ns=e.t_ns)))
    core.flush()
    return outs, core.counters


def sphere_errors(cell, outs):
    """Normalised errors (and errors in m) of the sphere centres fitted in the global clouds."""
    spheres = {k: v for k, v in cell.targets.items()
               if 'sphere' in v['type'] or 'ball' in v['type']}
    nees, errs = [], []
    for _, xyz, T, cov in outs:
        c = xyz.mean(axis=0)
        k = min(spheres, key=lambda k: np.linalg.norm(spheres[k]['xyz'] - c))
        true, radius = spheres[k]['xyz'], spheres[k]['radius']
        if np.linalg.norm(true - c) > 2.5 * radius:     # this view holds no sphere
            continue
        near = xyz[np.linalg.norm(xyz - true, axis=1) < 1.6 * radius]   # crop (speed only)
        fits = fit_spheres(near, nominal_radius=radius, known_radius=True,
                           sigma=cell.scanner.sigma)
        f = min(fits, key=lambda f: np.linalg.norm(f.centre - true))
        centre_scanner = transform_points(invert(T), f.centre)
        C = f.cov_centre + point_covariance_from_pose(T, cov, centre_scanner)[0]
        e = f.centre - true
        nees.append(float(e @ np.linalg.solve(C, e)))
        errs.append(e)
    return np.array(nees), np.array(errs)


def consistent(nees) -> tuple[bool, str]:
    k = nees.size
    lo, hi = chi2.ppf([(1 - LEVEL) / 2, (1 + LEVEL) / 2], 3 * k)
    top = chi2.ppf(SINGLE, 3)
    ok = lo <= nees.sum() <= hi and nees.max() <= top
    return ok, (f'K={k}: sum {nees.sum():.1f} in [{lo:.1f}, {hi:.1f}]?, max {nees.max():.1f} '
                f'<= {top:.1f}?')


@pytest.fixture(scope='module', params=['rlshs-sse', 'rlshs-inspection'])
def scenario(request):
    return request.param, _cells(request.param)


def test_sphere_centres_within_propagated_uncertainty(scenario):
    name, cells = scenario
    all_nees = []
    for cell, events in cells:
        ext = G.Extrinsics.from_files(cell.true_calibration(), cell.true_field())
        outs, counters = globalize_cell(cell, events, ext)
        n_scans = sum(1 for e in events if e.topic == '/scanner/points')
        assert counters['published'] >= 0.9 * n_scans, counters   # the gate keeps the scans
        nees, _errs = sphere_errors(cell, outs)
        assert nees.size >= 5, f'{name}: only {nees.size} spheres seen'
        all_nees.append(nees)
    nees = np.concatenate(all_nees)
    ok, msg = consistent(nees)
    assert ok, f'{name} with the true calibration and field: {msg}'


def test_wrong_calibration_fails_the_same_check(scenario):
    name, cells = scenario
    cell, events = cells[0]
    ext = G.Extrinsics.from_files(cell.true_calibration(), cell.true_field())
    ext.T_ics_scanner = ext.T_ics_scanner @ WRONG
    outs, _ = globalize_cell(cell, events, ext)
    nees, _ = sphere_errors(cell, outs)
    ok, msg = consistent(nees)
    assert not ok, f'{name}: a calibration 0.2 mm / 0.3 mrad off passed: {msg}'
