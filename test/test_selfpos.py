"""Self-positioning chain of a handheld scanner (sim/selfpos.py) and the bore fit."""
import numpy as np
import pytest

from lsmetro_ros.core.cylinder_fit import fit_cylinder
from lsmetro_ros.errors import DegenerateError
from lsmetro_ros.sim import selfpos as sp
from lsmetro_ros.sim.scene import Hole, PlanePatch, ray_cast

STRIP = sp.grid_targets(np.eye(4), (-0.1, 2.4), (-0.3, 0.3), 0.05)


def _frames(x0=-0.05, x1=2.3, step=0.01):
    xs = np.arange(x0, x1 + 1e-9, step)
    T = np.tile(np.eye(4), (len(xs), 1, 1))
    T[:, 0, 3] = xs
    return T


def _length_errors(sigma, seeds, lengths=(0.2, 2.2)):
    T = _frames()
    par = sp.SelfPositioning(sigma, 0.15, 0.01)
    out = []
    for s in seeds:
        E = sp.error_transforms(sp.track(T, STRIP, np.random.default_rng(s), par), T)
        row = []
        for L in lengths:
            q = sp.distort(np.array([[0.0, 0, 0.02], [L, 0, 0.02]]), T, E)
            row.append(np.linalg.norm(q[1] - q[0]) - L)
        out.append(row)
    return np.array(out)


def test_noise_free_chain_is_exact():
    T = _frames()
    est = sp.track(T, STRIP, np.random.default_rng(0), sp.SelfPositioning(0.0, 0.15, 0.01))
    assert np.allclose(est, T, atol=1e-9)


def test_error_grows_along_the_chain_and_with_the_target_noise():
    e = np.abs(_length_errors(25e-6, range(12)))
    # a random walk: the far end (2.2 m) wanders more than a point 0.2 m from the start
    assert e[:, 1].mean() > 1.5 * e[:, 0].mean()
    e4 = np.abs(_length_errors(100e-6, range(12)))
    ratio = e4.mean(0) / e.mean(0)
    assert np.all((ratio > 3.0) & (ratio < 5.0))        # ~linear in the target noise


def test_lost_tracking_raises():
    T = _frames()
    line = STRIP[np.isclose(STRIP[:, 1], 0.0)]              # one row of targets: collinear
    with pytest.raises(DegenerateError, match='collinear'):
        sp.track(T, line, np.random.default_rng(0), sp.SelfPositioning(2e-5, 0.15, 0.01))
    with pytest.raises(DegenerateError, match='known targets'):
        sp.track(_frames(step=0.5), STRIP, np.random.default_rng(0),
                 sp.SelfPositioning(2e-5, 0.15, 0.5))
    with pytest.raises(ValueError, match='T_world_frame'):
        sp.track(np.eye(4), STRIP, np.random.default_rng(0), sp.SelfPositioning(2e-5, 0.1, 0.1))


def test_selfpos_reads_the_instrument_file():
    par = sp.SelfPositioning.from_instrument('creaform-maxscan', sigma_scale=2.0)
    assert par.target_sigma_m == pytest.approx(5e-5) and par.min_targets == 4


def _bore_points(diameter, n=4000, sigma=20e-6, seed=0):
    rng = np.random.default_rng(seed)
    a = rng.uniform(0, 2 * np.pi, n)
    z = rng.uniform(-0.05, -0.01, n)
    r = diameter / 2 + sigma * rng.standard_normal(n)
    R = np.array([[1, 0, 0], [0, np.cos(0.01), -np.sin(0.01)], [0, np.sin(0.01), np.cos(0.01)]])
    return np.stack([r * np.cos(a), r * np.sin(a), z], axis=1) @ R.T + [2.0, 0.3, -0.6], R


@pytest.mark.parametrize('diameter', [0.500125, 0.3])
def test_cylinder_fit_recovers_the_bore(diameter):
    p, R = _bore_points(diameter)
    p[:20] += 0.002                                          # outliers, trimmed
    f = fit_cylinder(p, axis0=[0, 0, 1], centre0=[2.0, 0.3, -0.6], radius0=0.25)
    assert abs(f.diameter - diameter) < 5 * 2 * f.sigma_radius + 1e-7
    assert abs(abs(f.axis @ R[:, 2]) - 1) < 1e-7 and f.n_inliers < len(p)
    assert 0 < f.roundness < 12 * 20e-6


def test_cylinder_fit_bad_input():
    with pytest.raises(ValueError, match='points'):
        fit_cylinder(np.zeros((10, 2)), axis0=[0, 0, 1], centre0=[0, 0, 0], radius0=0.1)
    with pytest.raises(DegenerateError, match='points'):
        fit_cylinder(np.zeros((5, 3)), axis0=[0, 0, 1], centre0=[0, 0, 0], radius0=0.1)


def test_ray_cast_into_a_ring_bore_hits_its_inner_wall():
    d = 0.500125
    plate = PlanePatch([0, 0, 0], np.eye(3), (0.8, 0.8), [Hole(np.zeros(2), d, 1)], 0.06)
    a = np.linspace(0, 2 * np.pi, 50, endpoint=False)
    target = np.stack([d / 2 * np.cos(a), d / 2 * np.sin(a), np.full(50, -0.03)], axis=1)
    origin = np.array([0.0, 0.0, 0.3])                     # above the centre, looking down
    dirs = target - origin
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    t, idx = ray_cast(origin, dirs, [plate])
    hit = origin + t[:, None] * dirs
    assert np.all(idx == 0)
    assert np.allclose(np.hypot(hit[:, 0], hit[:, 1]), d / 2, atol=1e-9)
    assert np.allclose(hit[:, 2], -0.03, atol=1e-9)
    n = plate.normal_at(hit)
    assert np.allclose(np.einsum('ij,ij->i', n, hit * [1, 1, 0]), -d / 2, atol=1e-9)  # inward
