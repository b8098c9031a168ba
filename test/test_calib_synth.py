"""The synthetic generators of ``_synth`` produce what they claim."""
import numpy as np
from _synth import ball_scan


def test_ball_scan_has_plane_sphere_and_outliers():
    rng = np.random.default_rng(0)
    pts, centres, cap = ball_scan(rng, outlier_frac=0.05)
    d = np.abs(np.linalg.norm(pts - centres[0], axis=1) - 0.00635)
    n_sphere = int(np.sum(d < 1e-4))
    assert abs(n_sphere - len(cap[0])) < 0.05 * len(cap[0])
    zc = centres[0][2] + 1.3 * 0.00635
    assert np.sum(np.abs(pts[:, 2] - zc) < 1e-4) > 2 * n_sphere
