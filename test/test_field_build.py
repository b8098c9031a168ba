"""The field builder pipeline, CLI and files (issue 4): methods, report, round trip, errors."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from lsmetro_ros.core import fieldbuild as fb
from lsmetro_ros.core import network as nw
from lsmetro_ros.core.network_synth import calibrations, inject_gross_errors, make_network, to_rows
from lsmetro_ros.errors import DegenerateError, FileFormatError

GOLDEN = Path(__file__).resolve().parents[1] / 'bags' / 'rlshs-field'
REPORT_KEYS = {'methods', 'rejected', 'variance_factor', 'chi2_test_passed', 'stations',
               'gcps'}
METHOD_KEYS = {'transfer_error_mm', 'gcp_rms_error_mm', 'gcp_max_error_mm', 'crlb_ratio'}


def _build(seed=0, **kw):
    net = make_network(seed=seed)
    meas = fb.measurements_from_rows(to_rows(net))
    return net, meas, fb.build_field(meas, calibrations(net),
                                     truth=(net.T_world_tracker, net.X_world), **kw)


def test_report_has_the_issue_keys_and_the_methods_rank_as_expected():
    _, _, b = _build(seed=3)
    rep = b.report
    assert REPORT_KEYS <= set(rep)
    assert set(rep['methods']) == set(fb.METHODS)
    for m in fb.METHODS:
        assert METHOD_KEYS <= set(rep['methods'][m])
        assert {'max', 'mean'} <= set(rep['methods'][m]['transfer_error_mm'])
    te = {m: rep['methods'][m]['transfer_error_mm']['mean'] for m in fb.METHODS}
    assert te['best-fit'] == max(te.values())
    rms = {m: rep['methods'][m]['gcp_rms_error_mm'] for m in fb.METHODS}
    assert rms['lsmetro'] < rms['best-fit']
    json.dumps(rep)  # plain types only


def test_free_datum_build_and_methods():
    _, _, b = _build(seed=1, datum='free', method='rlshs')
    assert b.method == 'rlshs' and b.datum == 'free'
    assert 0.5 < b.report['methods']['lsmetro']['crlb_ratio'] < 1.6


def test_repeated_measurements_are_averaged():
    net = make_network(stations=3, gcps=16, seed=2)
    rows = to_rows(net)
    twice = {k: np.concatenate([v, v]) for k, v in rows.items()}
    twice['range'][len(rows['range']):] += 1e-5
    m1 = fb.measurements_from_rows(rows)
    m2 = fb.measurements_from_rows(twice)
    assert len(m2.obs) == len(m1.obs) and np.all(m2.repeats == 2)
    np.testing.assert_allclose(m2.obs.rae[:, 0], m1.obs.rae[:, 0] + 5e-6)
    np.testing.assert_allclose(m2.obs.sigma, m1.obs.sigma / np.sqrt(2))


def test_bar_check_rejects_the_bad_point_and_says_why():
    net = make_network(seed=5)
    rows = to_rows(net)
    bad_rows, bad = inject_gross_errors(rows, fraction=0.02, seed=5)
    meas = fb.measurements_from_rows(bad_rows)
    b = fb.build_field(meas, calibrations(net), truth=(net.T_world_tracker, net.X_world))
    injected = {(f'tracker_{int(rows["station"][i])}', int(rows['target_id'][i])) for i in bad}
    found = {(r['station'], r['gcp']) for r in b.rejected}
    assert injected <= found
    checks = [r for r in b.rejected if r['stage'] == 'bar-check']
    assert checks and all('tolerance' in r['reason'] and r['distances'] for r in checks)
    clean = fb.build_field(fb.measurements_from_rows(rows), calibrations(net),
                           truth=(net.T_world_tracker, net.X_world))
    assert (b.report['methods']['lsmetro']['gcp_rms_error_mm']
            <= 1.1 * clean.report['methods']['lsmetro']['gcp_rms_error_mm'])


def test_degenerate_inputs_give_clear_errors():
    net = make_network(stations=3, gcps=16, seed=0)
    rows = to_rows(net)
    # a station that sees fewer than 3 GCPs
    keep = ~((rows['station'] == 3) & (rows['target_id'] > 2))
    few = {k: v[keep] for k, v in rows.items()}
    with pytest.raises(DegenerateError, match='tracker_3'):
        fb.build_field(fb.measurements_from_rows(few), calibrations(net))
    # a bar without a calibrated length
    cals = calibrations(net)
    a, b_, _, s = cals[0].pairs[0]
    cals[0].pairs[0] = (a, b_, None, s)
    with pytest.raises(DegenerateError, match=f'bar bar_1: no calibrated length between '
                                              f'nests {a} and {b_}'):
        fb.build_field(fb.measurements_from_rows(rows), cals)
    # no GCP rows at all
    with pytest.raises(FileFormatError, match='no GCP measurements'):
        fb.measurements_from_rows({k: v[:0] for k, v in rows.items()}, source='my_bag')
    # collinear GCPs
    lin = make_network(stations=3, gcps=8, per_bar=8, seed=0)
    lin.X_world[:] = lin.X_world[0] + np.outer(np.linspace(0, 1, 8), [1.0, 0.2, 0.1])
    p = np.einsum('mji,mj->mi', lin.T_world_tracker[lin.obs.station, :3, :3],
                  lin.X_world[lin.obs.gcp] - lin.T_world_tracker[lin.obs.station, :3, 3])
    lin.obs.rae[:] = nw.spherical_from_cartesian(p)
    with pytest.raises(DegenerateError, match='collinear'):
        fb.build_field(fb.measurements_from_rows(to_rows(lin)), [])


def test_calibrations_from_both_file_forms():
    cert = {'artifacts': {'mdcc_1': {'type': 'mdcc', 'kind': 0, 'certified': True,
                                     'distance_sigma_m': 1e-6,
                                     'points': {1: [0, 0, 0], 2: [1, 0, 0]},
                                     'distances': [{'a': 1, 'b': 2, 'distance_m': 1.0}]},
                          'scanner_sphere': {'kind': 3, 'points': {9: [0, 0, 0]}}}}
    c = fb.calibrations_from_dict(cert)
    assert len(c) == 1 and c[0].pairs == [(1, 2, 1.0, 1e-6)]
    bars = {'format': 'lsmetro-bars', 'version': 1,
            'bars': [{'name': 'b', 'sigma_m': 2e-6, 'nests': {5: [0, 0, 0], 6: [0, 3, 4]}}]}
    c = fb.calibrations_from_dict(bars)
    assert c[0].pairs == [(5, 6, 5.0, 2e-6)]
    with pytest.raises(FileFormatError, match=r"bars\[0\].sigma_m"):
        fb.calibrations_from_dict({'bars': [{'nests': {1: [0, 0, 0]}}]}, source='x.yaml')
    uncert = {'artifacts': {'mdcc_9': {'type': 'mdcc', 'kind': 0, 'certified': False,
                                       'points': {1: [0, 0, 0], 2: [1, 0, 0]}}}}
    assert fb.calibrations_from_dict(uncert)[0].pairs[0][2] is None


@pytest.mark.skipif(not GOLDEN.exists(), reason='golden bag not present')
def test_cli_build_from_the_golden_bag_and_round_trip_to_the_globalizer(tmp_path):
    from lsmetro_ros.cli import main
    from lsmetro_ros.core.globalize import Extrinsics
    from lsmetro_ros.io.extrinsics import read_calibration, read_field

    out, rep = tmp_path / 'field.yaml', tmp_path / 'report.json'
    assert main(['field', 'build', str(GOLDEN), '--out', str(out), '--report', str(rep),
                 '--scenario', 'rlshs-field', '--quiet']) == 0
    report = json.loads(rep.read_text())
    assert REPORT_KEYS <= set(report) and report['stations'] == 4 and report['gcps'] == 40
    assert METHOD_KEYS <= set(report['methods']['lsmetro'])
    assert report['methods']['lsmetro']['crlb_ratio'] < 1.5
    fld = read_field(out)
    assert set(fld.stations) == {f'tracker_{k}' for k in range(1, 5)}
    assert len(fld.gcps) == 40 and fld.datum == 'station1' and fld.method == 'lsmetro'
    assert fld.provenance['inputs']['bag']['sha256']
    np.testing.assert_array_equal(fld.T_world('tracker_1'), np.eye(4))
    # the field against the true one (world = tracker_1 in rlshs-field)
    true = read_field(GOLDEN / 'field_true.yaml')
    for k in range(2, 5):
        d = fld.T_world(f'tracker_{k}')[:3, 3] - true.T_world(f'tracker_{k}')[:3, 3]
        sd = np.sqrt(np.diag(fld.stations[f'tracker_{k}'].covariance)[:3])
        assert np.all(np.abs(d) < 5 * sd + 1e-6)
    ext = Extrinsics.from_files(read_calibration(GOLDEN / 'calibration_true.yaml'), fld, {})
    assert set(ext.stations) >= {'tracker_2'}
    np.testing.assert_allclose(ext.stations['tracker_2'][0], fld.T_world('tracker_2'))


def test_cli_errors_name_the_file(tmp_path, capsys):
    from lsmetro_ros.cli import main

    assert main(['field', 'build', str(tmp_path / 'nope'), '--out', str(tmp_path / 'f.yaml'),
                 '--quiet']) == 1
    assert 'nope' in capsys.readouterr().err
    if GOLDEN.exists():
        trunc = tmp_path / 'trunc'
        shutil.copytree(GOLDEN, trunc)
        mcap = next(trunc.glob('*.mcap'))
        mcap.write_bytes(mcap.read_bytes()[:len(mcap.read_bytes()) // 3])
        assert main(['field', 'build', str(trunc), '--out', str(tmp_path / 'f.yaml'),
                     '--quiet']) == 1
        err = capsys.readouterr().err
        assert 'error:' in err and 'trunc' in err
        assert not (tmp_path / 'f.yaml').exists()


def test_study_reduced_form():
    """The 20-seed reproduction's reduced form (the full one is marked slow)."""
    from lsmetro_ros.pipeline.field import study

    res = study(seeds=2, gross=0.02)
    assert res['checks']['all_gross_errors_found']
    assert res['methods']['lsmetro']['crlb_ratio'] < 1.4
    assert res['methods']['best-fit']['transfer_error_mm']['mean'] < 0.1


@pytest.mark.slow
def test_study_20_seeds_meets_the_targets():
    from lsmetro_ros.pipeline.field import study

    seeds = 20      # the study's size in both forms (slow: make test-full only)
    res = study(seeds=seeds, gross=0.02)
    assert res['checks']['lsmetro_crlb_ratio_le_1.10']
    assert res['checks']['lsmetro_lowest_mean_gcp_rms']
    assert res['checks']['best_fit_worst_transfer_error']
    assert res['checks']['all_gross_errors_found']
    assert res['checks']['within_10_percent_of_clean']
    assert res['chi2_pass_rate'] >= 0.8
    under = study(seeds=seeds, sigma_scale=1 / 3)
    assert under['chi2_pass_rate'] == 0.0


def test_cli_refuses_a_bag_without_tracker_measurements(tmp_path, capsys):
    from lsmetro_ros.cli import main
    from lsmetro_ros.io.bag import BagWriter

    empty = tmp_path / 'empty_bag'
    with BagWriter(empty) as w:
        w.add_topic('/tracker/measurements', 'sensor_msgs/msg/PointCloud2')
    assert main(['field', 'build', str(empty), '--out', str(tmp_path / 'f.yaml'),
                 '--quiet']) == 1
    err = capsys.readouterr().err
    assert 'empty_bag' in err and 'no /tracker/measurements' in err


def test_rlshs_field_file_covariance_by_bootstrap():
    net = make_network(stations=4, gcps=24, seed=11)
    meas = fb.measurements_from_rows(to_rows(net))
    cals = calibrations(net)
    first = fb.build_field(meas, cals, method='rlshs', methods=('rlshs',), bootstrap=0)
    boot = fb.build_field(meas, cals, method='rlshs', methods=('rlshs',), bootstrap=12)
    assert boot.result.info['covariance'].startswith('parametric bootstrap')
    assert np.all(np.linalg.eigvalsh(boot.result.cov_gcp) > 0)
    # the first-order formula is too optimistic (see bootstrap_covariance)
    assert (np.trace(boot.result.cov_gcp.sum(0)) > 1.5 * np.trace(first.result.cov_gcp.sum(0)))
    assert np.all(boot.result.cov_station[0] == 0)


@pytest.mark.slow
def test_rlshs_bootstrap_covariance_matches_monte_carlo_scatter():
    from lsmetro_ros.core.se3 import boxminus

    E, C, D, CS = [], [], [], []
    for s in range(30):
        net = make_network(stations=4, gcps=24, seed=11, noise_seed=s)
        meas = fb.measurements_from_rows(to_rows(net))
        r = fb.build_field(meas, calibrations(net), snooping=False, method='rlshs',
                           methods=('rlshs',), bootstrap=40).result
        E.append(r.X_world - net.X_world)
        C.append(r.cov_gcp)
        D.append(boxminus(r.T_world_tracker[2], net.T_world_tracker[2]))
        CS.append(r.cov_station[2])
    ratio = np.mean(np.array(E) ** 2, 0) / np.diagonal(np.mean(C, 0), axis1=1, axis2=2)
    assert 0.75 < ratio.mean() < 1.35
    ratio_s = np.mean(np.array(D) ** 2, 0) / np.diag(np.mean(CS, 0))
    assert np.all((ratio_s > 0.4) & (ratio_s < 1.6))
