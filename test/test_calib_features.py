"""Hole centres of key local features (RLSHS §5.5)."""

import numpy as np
import pytest
from _synth import random_pose

from lsmetro_ros.core.features import fit_circle_2d, fit_hole, fit_holes
from lsmetro_ros.core.se3 import transform_points
from lsmetro_ros.errors import DegenerateError, InputError


def _patch(rng, *, hole_r=0.003, c=(0.001, -0.002), spacing=1e-4, sigma=1e-5, hole=True,
           with_pose=False):
    g = np.arange(-0.01, 0.01, spacing)
    U, V = np.meshgrid(g, g)
    uv = np.c_[U.ravel(), V.ravel()]
    if hole:
        uv = uv[np.linalg.norm(uv - c, axis=1) > hole_r]
    p = np.c_[uv, rng.normal(0, sigma, len(uv))]
    T = random_pose(rng, t_scale=0.1, angle=0.6)
    out = transform_points(T, p), transform_points(T, np.array([[c[0], c[1], 0.0]]))[0]
    return (*out, T) if with_pose else out


def test_hole_centre_recovered_with_covariance():
    rng = np.random.default_rng(0)
    errs, covs = [], []
    for _ in range(8):
        pts, c_true = _patch(rng)
        f = fit_hole(pts, nominal_radius=0.003)
        errs.append(f.centre - c_true)
        covs.append(f.cov_centre)
        assert abs(f.radius - 0.003) < 2e-5  # the edge's radius (the ring's less w / 2)
    E = np.array(errs)
    assert np.sqrt(np.mean(np.sum(E ** 2, 1))) < 1e-5
    assert np.all(np.isfinite(covs)) and np.all(np.linalg.eigvalsh(np.mean(covs, 0)) > 0)


def test_circle_fit_known_arc():
    th = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    uv = np.c_[1 + 2 * np.cos(th), -1 + 2 * np.sin(th)]
    c, r, _cov, rms = fit_circle_2d(uv)
    assert np.allclose(c, [1, -1]) and r == pytest.approx(2) and rms < 1e-12


def test_no_hole_refused():
    rng = np.random.default_rng(1)
    pts, _ = _patch(rng, hole=False)
    with pytest.raises(DegenerateError, match='no hole'):
        fit_hole(pts)


def test_hole_far_from_nominal_refused():
    rng = np.random.default_rng(2)
    pts, _ = _patch(rng)
    with pytest.raises(DegenerateError, match='far from nominal'):
        fit_hole(pts, nominal_radius=0.006)


def test_hole_passes_must_be_positive():
    rng = np.random.default_rng(3)
    pts, _ = _patch(rng)
    with pytest.raises(InputError, match='max_passes'):
        fit_hole(pts, max_passes=0)


def _normalised_in_plane(fit, rng, n, *, hole_r=0.003, spacing=1e-4):
    """n patches with the hole at a random offset inside one grid cell (the hole does not
    know the scanner's grid): centre errors (n, 2) m and their z^2 on the in-plane 2x2
    covariance, both in the patch's own plane frame."""
    errs, z2 = [], []
    for _ in range(n):
        c = np.array([0.001, -0.002]) + rng.uniform(0.0, spacing, 2)
        pts, c_true, T = _patch(rng, c=c, hole_r=hole_r, spacing=spacing, with_pose=True)
        f = fit(pts)
        R = T[:3, :3]
        e = (R.T @ (f.centre - c_true))[:2]
        C = (R.T @ f.cov_centre @ R)[:2, :2]
        errs.append(e)
        z2.append(e @ np.linalg.solve(C, e))
    return np.array(errs), np.array(z2)


def test_hole_centre_covariance_matches_scatter():
    # the edge of a sampled hole is the grid's quantization of it; with the ring re-selected
    # around the fitted circle until it stops changing, the a-posteriori covariance of the
    # circle fit matches the centre's scatter (docs/calibration.md: z^2 per dof 0.6-1.8 for
    # radii 0.5-12.5 mm, spacings 0.05-0.2 mm).  The former two-pass selection left the
    # centre pulled towards the empty-circle guess: 11.4 um rms and z^2 per dof 4.1 here.
    rng = np.random.default_rng(11)
    errs, z2 = _normalised_in_plane(lambda p: fit_hole(p, nominal_radius=0.003), rng, 25)
    per_dof = float(np.mean(z2) / 2)
    assert 0.5 < per_dof < 2.0, per_dof          # 50 dof: the 1 % band is 0.56-1.59
    assert np.sqrt(np.mean(np.sum(errs ** 2, 1))) < 8e-6


def test_boundary_hole_centre_covariance_matches_scatter():
    # fit_holes (the feature node's) fits the boundary points: the same check
    rng = np.random.default_rng(12)
    errs, z2 = _normalised_in_plane(lambda p: fit_holes(p)[0], rng, 25)
    per_dof = float(np.mean(z2) / 2)
    assert 0.5 < per_dof < 2.0, per_dof
    assert np.sqrt(np.mean(np.sum(errs ** 2, 1))) < 8e-6
