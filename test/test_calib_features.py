"""Hole centres of key local features (RLSHS §5.5)."""
import sys
from pathlib import Path

import numpy as np
import pytest

from lsmetro_ros.core.features import fit_circle_2d, fit_hole
from lsmetro_ros.core.se3 import transform_points
from lsmetro_ros.errors import DegenerateError

sys.path.insert(0, str(Path(__file__).parent))  # the synthetic helpers beside this file
from test_calib_synth import random_pose  # noqa: E402


def _patch(rng, *, hole_r=0.003, c=(0.001, -0.002), spacing=1e-4, sigma=1e-5, hole=True):
    g = np.arange(-0.01, 0.01, spacing)
    U, V = np.meshgrid(g, g)
    uv = np.c_[U.ravel(), V.ravel()]
    if hole:
        uv = uv[np.linalg.norm(uv - c, axis=1) > hole_r]
    p = np.c_[uv, rng.normal(0, sigma, len(uv))]
    T = random_pose(rng, t_scale=0.1, angle=0.6)
    return transform_points(T, p), transform_points(T, np.array([[c[0], c[1], 0.0]]))[0]


def test_hole_centre_recovered_with_covariance():
    rng = np.random.default_rng(0)
    errs, covs = [], []
    for _ in range(8):
        pts, c_true = _patch(rng)
        f = fit_hole(pts, nominal_radius=0.003)
        errs.append(f.centre - c_true)
        covs.append(f.cov_centre)
        assert abs(f.radius - 0.003) < 1e-4  # edge bias about half a spacing
    E = np.array(errs)
    assert np.sqrt(np.mean(np.sum(E ** 2, 1))) < 1e-5
    assert np.all(np.isfinite(covs)) and np.all(np.linalg.eigvalsh(np.mean(covs, 0)) > 0)


def test_circle_fit_known_arc():
    th = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    uv = np.c_[1 + 2 * np.cos(th), -1 + 2 * np.sin(th)]
    c, r, cov, rms = fit_circle_2d(uv)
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


@pytest.mark.xfail(strict=True, reason='known: the hole-centre covariance is a-posteriori from '
                   'the edge residuals, but the edge error is grid quantization, not white '
                   'noise: the scatter is ~3-4x the reported variance (docs/calibration.md)')
def test_hole_centre_covariance_matches_scatter():
    rng = np.random.default_rng(11)
    errs, covs = [], []
    for _ in range(25):
        pts, c_true = _patch(rng)
        f = fit_hole(pts, nominal_radius=0.003)
        errs.append(f.centre - c_true)
        covs.append(f.cov_centre)
    ratio = np.var(errs, axis=0) / np.diag(np.mean(covs, axis=0))
    assert np.all(ratio < 2.0), ratio
