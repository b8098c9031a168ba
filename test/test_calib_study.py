"""Issue 5's targets over 20 seeds (slow: `make test-full`), and their reduced form on one
seed of the simulated cells (default run: the module fixtures of the method tests)."""
import pytest

from lsmetro_ros.pipeline.calibrate import study


@pytest.mark.slow
def test_rlshs_mnct_targets_over_20_seeds():
    out = study('rlshs-mnct', range(20))
    m = out['methods']
    assert not out['failures']
    # the paper's order and size (Fig. 11), each within a factor of 2
    assert m['conventional']['within_2x_of_paper'] and m['rlshs-mnct']['within_2x_of_paper']
    assert m['rlshs-mnct']['calibration_error_mm']['mean'] < \
        m['conventional']['calibration_error_mm']['mean']
    # ours: better than both on the paper's measure and on the rotation against truth,
    # efficient (translation against truth: within 5 % of the best, see docs/calibration.md)
    for other in ('conventional', 'rlshs-mnct'):
        assert out['lsmetro_better_than'][other]['calibration_error']
        assert out['lsmetro_better_than'][other]['rotation_error']
        assert m['lsmetro']['translation_error_mm']['rms'] < \
            1.05 * m[other]['translation_error_mm']['rms']
    assert m['lsmetro']['crlb_ratio'] <= 1.10


@pytest.mark.slow
def test_igps_cal_targets_over_20_seeds():
    out = study('igps-cal', range(20))
    m = out['methods']
    # Table 2's order and size (the paper measure held out on the verification run, §5.1)
    assert m['igps-tracker']['calibration_error_mm']['mean'] < \
        m['igps-no-tracker']['calibration_error_mm']['mean']
    assert m['igps-tracker']['within_2x_of_paper'] and m['igps-no-tracker']['within_2x_of_paper']
    # the measure is not in-sample: with the true calibration it is well above zero
    assert m['lsmetro']['true_X_calibration_error_mm'] > 0.02
    # ours improves on both against truth and is efficient
    for other in ('igps-tracker', 'igps-no-tracker'):
        assert out['lsmetro_better_than'][other]['translation_error']
        assert out['lsmetro_better_than'][other]['rotation_error']
    assert m['lsmetro']['crlb_ratio'] <= 1.10


def test_paired_differences_per_seed():
    """The paired comparison matches seeds (a method that failed on a seed is left out) and
    gives the mean and standard error of the per-seed differences."""
    import numpy as np

    from lsmetro_ros.pipeline.calibrate import _paired

    def rep(seed, ce, floor):
        return {'seed': seed, 'calibration_error_mm': {'mean': ce},
                'true_calibration_error_mm': floor}

    runs = {'lsmetro': [rep(0, 1.0, 0.9), rep(1, 2.0, 1.8), rep(2, 3.0, 2.9)],
            'igps-tracker': [rep(0, 1.5, 0.9), rep(2, 2.0, 2.9)]}
    out = _paired(runs, ['igps-tracker'])
    d = out['lsmetro_minus_igps-tracker']
    assert d['n'] == 2 and d['mean'] == 0.25
    assert d['se'] == np.std([-0.5, 1.0], ddof=1) / np.sqrt(2)
    assert out['lsmetro_minus_true_calibration']['n'] == 3
    assert np.isclose(out['lsmetro_minus_true_calibration']['mean'], (0.1 + 0.2 + 0.1) / 3)
