"""Sphere centres: Jacobian, covariance against scatter, the RLSHS §3.2 chain against its
CRLB with a background plane and 5 % outliers, and each bad input by name."""

import numpy as np
import pytest
from _synth import ball_scan, full_size, ray_noise_crlb

from lsmetro_ros.core.sphere_fit import (
    fit_probed_sphere,
    fit_sphere,
    fit_spheres,
    ransac_sphere,
    sphere_jacobian,
)
from lsmetro_ros.errors import DegenerateError, InputError

R = 0.00635  # 0.5 in ball, m


def _cap(rng, n=400, c=(0.01, 0.02, 0.3), r=R, max_angle=70.0, sigma=0.0):
    th = np.radians(rng.uniform(0, max_angle, n))
    ph = rng.uniform(0, 2 * np.pi, n)
    u = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), -np.cos(th)], axis=1)
    p = np.asarray(c) + (r + rng.normal(0, sigma, n))[:, None] * u if sigma else \
        np.asarray(c) + r * u
    return p, u


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(1)
    p, _ = _cap(rng, 50, sigma=1e-5)
    x = np.array([0.0101, 0.0199, 0.3002, R * 1.01])

    def res(x):
        return np.linalg.norm(p - x[:3], axis=1) - x[3]

    J = sphere_jacobian(p, x[:3])
    h = 1e-7
    Jn = np.stack([(res(x + h * e) - res(x - h * e)) / (2 * h) for e in np.eye(4)], axis=1)
    assert np.abs(J - Jn).max() < 1e-6


@pytest.mark.parametrize('known', [False, True])
def test_fit_recovers_centre_and_covariance_matches_scatter(known):
    rng = np.random.default_rng(2)
    sigma = 10e-6
    c_true = np.array([0.01, 0.02, 0.3])
    cs, covs = [], []
    for _ in range(300):
        p, _ = _cap(rng, 200, c=c_true, sigma=sigma)
        f = fit_sphere(p, radius=R if known else None, sigma=sigma)
        cs.append(f.centre - c_true)
        covs.append(f.cov_centre)
        if not known:
            assert abs(f.radius - R) < 10 * f.sigma_radius
    E = np.array(cs)
    C = np.mean(covs, axis=0)
    # Monte Carlo: normalised errors have unit variance per axis (300 trials: +-20 %)
    ratio = np.var(E, axis=0) / np.diag(C)
    assert np.all((ratio > 0.75) & (ratio < 1.3)), ratio
    assert np.abs(E.mean(axis=0)).max() < 4 * np.sqrt(np.diag(C).max() / 300)


def test_aposteriori_covariance_without_sigma():
    rng = np.random.default_rng(3)
    p, _ = _cap(rng, 500, sigma=20e-6)
    f0 = fit_sphere(p, sigma=20e-6)
    f1 = fit_sphere(p)
    assert 0.8 < np.trace(f1.cov_centre) / np.trace(f0.cov_centre) < 1.25
    assert 15e-6 < f1.rms < 25e-6


def test_probe_radius_offset():
    rng = np.random.default_rng(4)
    r_smr = 0.00635
    p, _ = _cap(rng, 100, r=0.0127 + r_smr, max_angle=80, sigma=2e-6)
    f = fit_probed_sphere(p, sphere_radius=0.0127, probe_radius=r_smr)
    assert np.linalg.norm(f.centre - [0.01, 0.02, 0.3]) < 5e-6
    assert f.radius == pytest.approx(0.0127 + r_smr)


def _trial(seed, n_balls=1):
    rng = np.random.default_rng(seed)
    sigma = 12.5e-6
    pts, centres, cap = ball_scan(rng, R=R, sigma=sigma, outlier_frac=0.05, n_balls=n_balls)
    fits = fit_spheres(pts, nominal_radius=R, known_radius=True, seed=seed)
    return fits, centres, cap, sigma


def test_chain_on_ball_scan_with_plane_and_outliers_is_within_2x_crlb():
    """The issue's target: 0.5 in ball, background plane, 5 % outliers: error <= 2x CRLB."""
    n = 20 if full_size() else 6
    errs, crlb = [], []
    for seed in range(n):
        fits, centres, cap, sigma = _trial(seed)
        assert len(fits) == 1
        errs.append(fits[0].centre - centres[0])
        crlb.append(ray_noise_crlb(cap[0], centres[0], sigma))
    rms = np.sqrt(np.mean(np.sum(np.array(errs) ** 2, axis=1)))
    bound = np.sqrt(np.trace(np.mean(crlb, axis=0)))
    assert rms < 2.0 * bound, (rms, bound)


def test_chain_separates_several_balls():
    fits, centres, _, _ = _trial(7, n_balls=3)
    assert len(fits) == 3
    found = np.array(sorted(f.centre[0] for f in fits))
    assert np.allclose(found, sorted(c[0] for c in centres), atol=5e-6)
    for f in fits:
        assert f.inliers is not None and f.inliers.size == f.n_inliers


def test_ransac_sphere_finds_inliers():
    rng = np.random.default_rng(5)
    p, _ = _cap(rng, 300, sigma=5e-6)
    junk = rng.uniform(-0.01, 0.01, (100, 3)) + [0.01, 0.02, 0.3]
    c, _r, mask = ransac_sphere(np.vstack([p, junk]), radius=R, radius_tolerance=R / 10,
                               threshold=5e-5, rng=0)
    assert mask[:300].mean() > 0.95 and mask[300:].mean() < 0.2
    assert np.linalg.norm(c - [0.01, 0.02, 0.3]) < 1e-4  # a minimal-sample estimate


# --- bad input, each by name ---------------------------------------------------------------

def test_too_few_points():
    with pytest.raises(DegenerateError, match='too few points'):
        fit_sphere(np.eye(3))


def test_coplanar_points():
    rng = np.random.default_rng(6)
    p = np.c_[rng.uniform(size=(50, 2)), np.zeros(50)]
    with pytest.raises(DegenerateError, match='coplanar'):
        fit_sphere(p)


def test_bad_radius_argument():
    rng = np.random.default_rng(6)
    p, _ = _cap(rng, 50)
    with pytest.raises(InputError, match='radius'):
        fit_sphere(p, radius=-1.0)


def test_radius_far_from_nominal():
    rng = np.random.default_rng(8)
    pts, _, _ = ball_scan(rng, R=R, radius_true=1.4 * R, outlier_frac=0.0)
    with pytest.raises(DegenerateError, match=r'far from nominal|no sample has a radius'):
        fit_spheres(pts, nominal_radius=R)


def test_too_few_inliers():
    rng = np.random.default_rng(9)
    pts, _, _ = ball_scan(rng, R=R, spacing=0.4e-3, outlier_frac=0.0)
    with pytest.raises(DegenerateError, match='too few inliers'):
        fit_spheres(pts, nominal_radius=R, voxel_size=0.0, min_cluster_points=10,
                    min_inliers=5000)


def test_expected_count_enforced():
    rng = np.random.default_rng(10)
    pts, _, _ = ball_scan(rng, R=R, n_balls=2)
    with pytest.raises(DegenerateError, match='found 2 of 3'):
        fit_spheres(pts, nominal_radius=R, expected=3)


def test_nan_points_refused():
    with pytest.raises(InputError, match='points'):
        fit_sphere(np.full((10, 3), np.nan))
