"""SSE pipeline: predicted distance sigmas agree with the errors; understated pose noise is
caught by the chi-square test (so the test can fail)."""
import numpy as np
import pytest
from scipy.stats import chi2

from lsmetro_ros.sim.cell import Cell
from lsmetro_ros.verify import centres as ce
from lsmetro_ros.verify import common as cm
from lsmetro_ros.verify import sse


@pytest.fixture(scope='module')
def run():
    cell = Cell(cm.reduced_scenario('rlshs-sse', stations=3), seed=5, grid_spacing_m=6e-4,
                tracker_noise_scale=4.0)
    events = cell.events()
    fits = ce.fit_scans(events, nominal_radius=0.0127, sigma=1.25e-5, plate=True)
    truth = {i: np.asarray(r['xyz']) for i, r in cell.targets.items()
             if r['type'] == 'ceramic_sphere'}
    return cell, events, fits, truth


def _sse(run, events=None, mode='dwell', plate_aid=None):
    cell, ev, fits, truth = run
    fld, cal = cell.true_field(), cell.true_calibration()
    return sse.sse_from_events(events or ev, cell.certificates(),
                               T_world_station=cm.station_poses(fld),
                               T_ics_scanner=cal.T_ics_scanner, cov_ics_scanner=cal.covariance,
                               reference=truth, pose_mode=mode, fits=fits, truth=truth,
                               gate_m=0.02, plate_aid=plate_aid)


def test_sse_rows_sigmas_and_consistency(run):
    o = _sse(run)
    assert len(o.spacing.rows) == 6 and set(o.spacing.per_distance) == {'D1', 'D2'}
    assert np.all(o.sigmas_m > 1e-5) and np.all(o.sigmas_m < 1e-3)
    assert o.test['passed'], o.test
    # one pose shot per scan is noisier than the fused shots of the resting scanner
    n = _sse(run, mode='nearest')
    assert np.mean(n.sigmas_m) > 1.3 * np.mean(o.sigmas_m)
    # the sphere errors against truth agree with their predicted covariance (3 dof each):
    # their sum is a chi-square on 3K dof, tested two-sided at 0.1 % each side (seed 5:
    # 39.7 on 36 dof; a covariance off by 2x in variance falls outside [15.3, 68.0])
    z2 = [e @ np.linalg.solve(o.cov_centres[3 * k:3 * k + 3, 3 * k:3 * k + 3], e)
          for k, e in enumerate(o.sphere_errors)]
    dof = 3 * len(z2)
    assert len(z2) >= 10
    assert chi2.ppf(0.001, dof) < np.sum(z2) < chi2.ppf(0.999, dof), (np.sum(z2), dof)


def test_understated_pose_covariance_fails_the_chi2(run):
    _cell, ev, _fits, _truth = run

    def shrink(e):
        if e.topic != '/tracker/ics_pose':
            return e
        return e._replace(payload={**e.payload, 'covariance': e.payload['covariance'] / 100})

    o = _sse(run, events=[shrink(e) for e in ev])
    assert not o.test['passed'] and o.test['statistic'] > o.test['upper']


def test_plate_aid_tightens_the_distances_and_stays_consistent(run):
    base = _sse(run)
    aided = _sse(run, plate_aid={'flatness_rad': 2e-5, 'flatness_m': 2e-5})
    assert aided.info['plate_aided_placements'] == 3
    assert np.mean(aided.sigmas_m) < 0.7 * np.mean(base.sigmas_m)
    assert aided.test['passed'], aided.test
    e_b = np.sqrt(np.mean(base.errors_m ** 2))
    e_a = np.sqrt(np.mean(aided.errors_m ** 2))
    assert e_a < e_b
