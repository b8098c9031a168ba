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
