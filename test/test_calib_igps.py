"""The iGPS calibration run (iGPS paper §4): M-A, M-B and the lsmetro adjustment on the
simulated igps-cal cell (reduced: thin clouds), and the bad inputs of an iGPS run."""
import numpy as np
import pytest

from lsmetro_ros.core.calibration import IgpsData, calibrate, calibrate_igps, igps_data_from_events
from lsmetro_ros.errors import DegenerateError, InputError


@pytest.fixture(scope='module')
def igps_run():
    import os

    from lsmetro_ros.sim.cell import Cell

    full = os.environ.get('LSMETRO_FULL') == '1'
    cell = Cell('igps-cal', seed=2, max_points=None if full else 15000)
    data = igps_data_from_events(cell.events(), cell.certificates())
    return data, cell.truth()


@pytest.fixture(scope='module')
def igps_results(igps_run):
    data, truth = igps_run
    return {m: calibrate(m, data, truth=truth)
            for m in ('igps-tracker', 'igps-no-tracker', 'lsmetro')}


@pytest.mark.parametrize('method', ['igps-tracker', 'igps-no-tracker', 'lsmetro'])
def test_igps_methods_end_to_end(igps_run, igps_results, method):
    data, _truth = igps_run
    assert data.probe_id is not None and len(data.dwells) >= 8
    r = igps_results[method]
    rep = r.report
    for key in ('method', 'calibration_error_mm', 'rotation_error_deg', 'translation_error_mm',
                'crlb_ratio'):
        assert key in rep
    assert 0.005 < rep['calibration_error_mm']['mean'] < 0.2
    assert rep['translation_error_mm'] < 0.1
    assert np.all(np.linalg.eigvalsh(r.cov) > 0)


def test_lsmetro_is_the_best_determined_and_efficient(igps_results):
    """One seed cannot rank errors (the 20-seed study does); what must hold on every seed:
    the joint adjustment's covariance is the smallest and its error is CRLB-sized."""
    ls = igps_results['lsmetro']
    for m in ('igps-tracker', 'igps-no-tracker'):
        assert np.trace(ls.cov[:3, :3]) < np.trace(igps_results[m].cov[:3, :3])
    assert ls.report['crlb_ratio'] < 3.0
    assert ls.report['translation_error_mm'] < 4 * ls.report['crlb_sigma_translation_mm']


def test_three_point_sensor_frame_gives_the_same_calibration(igps_run):
    data, truth = igps_run
    d3 = IgpsData(data.dwells, data.board_nominal, data.board_sigma, data.sphere_radius,
                  data.receivers_nominal, data.probe_id, data.probe_igps, data.T_igps_tracker,
                  frame_points=3)
    r3 = calibrate_igps(d3, 'igps-no-tracker', truth=truth)
    r4 = calibrate_igps(data, 'igps-no-tracker', truth=truth)
    assert abs(r3.report['translation_error_mm'] - r4.report['translation_error_mm']) < 0.1


def test_ma_without_tracker_refused(igps_run):
    data, _ = igps_run
    d = IgpsData(data.dwells, data.board_nominal, data.board_sigma, data.sphere_radius,
                 data.receivers_nominal, None, None, None)
    with pytest.raises(DegenerateError, match='needs the tracker'):
        calibrate_igps(d, 'igps-tracker')


def test_mb_too_few_poses(igps_run):
    data, _ = igps_run
    d = IgpsData(data.dwells[:2], data.board_nominal, data.board_sigma, data.sphere_radius,
                 data.receivers_nominal, data.probe_id, data.probe_igps, data.T_igps_tracker)
    with pytest.raises(DegenerateError, match='too few poses'):
        calibrate_igps(d, 'igps-no-tracker')


def test_ma_collinear_centres_refused(igps_run):
    data, _ = igps_run
    # only the views aimed at the probed sphere: it sits at the same place in the scanner frame
    aimed = [d for d in data.dwells if len(d.spheres) == 1]
    assert len(aimed) >= 2
    d = IgpsData(aimed * 2, data.board_nominal, data.board_sigma, data.sphere_radius,
                 data.receivers_nominal, data.probe_id, data.probe_igps, data.T_igps_tracker)
    with pytest.raises(DegenerateError, match=r'rotation undetermined|collinear'):
        calibrate_igps(d, 'igps-tracker')


def test_wrong_method_and_certificates(igps_run):
    data, _ = igps_run
    with pytest.raises(InputError, match='method'):
        calibrate_igps(data, 'rlshs-mnct')
    with pytest.raises(InputError, match='sphere_board'):
        igps_data_from_events([], {'artifacts': {}})


def test_centre_covariance_carries_the_scanner_strain(igps_run):
    """With the data sheet's per-exposure strain (rig.scanner.per_scan_strain) each centre's
    covariance grows by (s^2 / 2)(|c|^2 I + c c^T); without it, only the fit's is left."""
    import copy

    from lsmetro_ros.sim.cell import Cell

    cell = Cell('igps-cal', seed=2, max_points=15000)
    ev, cert = cell.events(), cell.certificates()
    s = 3.0e-4
    c0, c1 = copy.deepcopy(cert), copy.deepcopy(cert)
    c0.setdefault('rig', {})['scanner'] = {'per_scan_strain': 0.0}
    c1.setdefault('rig', {})['scanner'] = {'per_scan_strain': s}
    d0, d1 = igps_data_from_events(ev, c0), igps_data_from_events(ev, c1)
    # the sphere farthest from the scanner frame's origin (the middle of its volume)
    j, i = max(((j, i) for j, d in enumerate(d0.dwells) for i in d.spheres),
               key=lambda k: np.linalg.norm(d0.dwells[k[0]].spheres[k[1]][0]))
    c, C0 = d0.dwells[j].spheres[i]
    C1 = d1.dwells[j].spheres[i][1]
    assert np.linalg.norm(c) > 0.02
    expect = 0.5 * s ** 2 * (c @ c * np.eye(3) + np.outer(c, c))
    assert np.allclose(C1 - C0, expect, rtol=1e-9, atol=1e-20)
    assert np.trace(C1) > 10 * np.trace(C0)


def test_probe_covariance_carries_the_alignment_misfit(igps_run):
    """The probed centre in the igps frame carries the iGPS static error the monument
    alignment's misfit shows (a constant part, iGPS Table 1), not only the white scatter."""
    data, _ = igps_run
    s2 = data.T_igps_tracker[2]
    assert (20e-6) ** 2 < s2 < (80e-6) ** 2          # Table 1 level per axis
    assert np.trace(data.probe_igps[1]) > 3 * s2
