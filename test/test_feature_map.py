"""Feature association and fusion in the world frame."""
import numpy as np
import pytest
from _stats import assert_cov_close

from lsmetro_ros.core import se3
from lsmetro_ros.core.feature_map import FeatureMap, world_feature_covariance
from lsmetro_ros.errors import InputError


def test_association_and_fusion_monte_carlo():
    rng = np.random.default_rng(0)
    truth = np.array([[1.0, 2.0, 0.5], [1.01, 2.0, 0.5], [3.0, 0.0, 1.0]])
    C = np.diag([4e-10, 1e-10, 9e-10])
    Cc = np.eye(3) * 1e-11
    errs = []
    for _trial in range(300):
        fm = FeatureMap(gate_m=0.003)
        for _ in range(4):
            for t in truth:
                fm.add('sphere', rng.multivariate_normal(t, C), C, 0.00635, cov_common=Cc)
        assert len(fm) == 3
        f = fm.features()[0]
        assert f.n_obs == 4
        np.testing.assert_allclose(f.cov, C / 4 + Cc)
        errs.append(f.centre - truth[0])
    # the independent part of the scatter is C / 4
    assert_cov_close(np.cov(np.array(errs).T), C / 4, tol=0.25)


def test_kind_and_radius_separate_features():
    fm = FeatureMap(gate_m=0.003)
    fm.add('sphere', [0, 0, 0], np.eye(3) * 1e-10, 0.006)
    fm.add('hole', [0, 0, 0], np.eye(3) * 1e-10, 0.006)
    fm.add('sphere', [0, 0, 0.0001], np.eye(3) * 1e-10, 0.012)
    assert len(fm) == 3
    with pytest.raises(InputError, match='kind: expected one of'):
        fm.add('cone', [0, 0, 0], np.eye(3), 0.01)


def test_world_feature_covariance_adds_pose_part():
    T = se3.pose_from_xi([5, 1, 0.5, 0.1, 0.2, 0.3])
    cov6 = np.diag([1e-10] * 3 + [1e-10] * 3)
    c = se3.transform_points(T, [[0.0, 0.0, 0.2]])[0]
    cov = world_feature_covariance(c, np.zeros((3, 3)), T, cov6)
    # translation part 1e-10 plus rotation part (0.2 m lever, 1e-5 rad sigma) in 2 axes
    ev = np.sort(np.linalg.eigvalsh(cov))
    np.testing.assert_allclose(ev, [1e-10, 1e-10 + 0.04e-10, 1e-10 + 0.04e-10], rtol=1e-6)


def test_fit_holes_finds_every_hole_and_ignores_the_view_border():
    from lsmetro_ros.core.features import fit_holes

    rng = np.random.default_rng(4)
    h = 0.1e-3
    u, v = np.meshgrid(np.arange(-13.5e-3, 13.5e-3, h), np.arange(-22.5e-3, 22.5e-3, h))
    uv = np.c_[u.ravel(), v.ravel()] + rng.uniform(-h / 4, h / 4, (u.size, 2))
    holes = {'big': (np.array([0.0, -4e-3]), 6e-3), 'small': (np.array([2e-3, 14e-3]), 2e-3),
             'cut': (np.array([13.5e-3, -18e-3]), 3e-3)}   # cut by the field of view
    keep = np.ones(len(uv), bool)
    for c, r in holes.values():
        keep &= np.linalg.norm(uv - c, axis=1) > r
    uv = uv[keep]
    T = se3.pose_from_xi([4.0, -1.0, 0.8, 0.3, -0.2, 0.5])
    pts = se3.transform_points(T, np.c_[uv, rng.normal(0, 10e-6, len(uv))])
    fits = fit_holes(pts)
    found = {}
    for f in fits:
        c_uv = se3.transform_points(se3.invert(T), f.centre[None])[0, :2]
        name = min(holes, key=lambda k: np.linalg.norm(holes[k][0] - c_uv))
        found[name] = (np.linalg.norm(holes[name][0] - c_uv), f.radius - holes[name][1])
    assert {'big', 'small'} <= set(found)
    for name in ('big', 'small'):
        err, dr = found[name]
        assert err < 15e-6, (name, err)
        assert -h < dr < h, (name, dr)
    if 'cut' in found:          # a cut hole, if kept, is kept right
        assert found['cut'][0] < 100e-6
