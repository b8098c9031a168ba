"""lsmetro reproduce rlshs, reduced: rows computed (seed and noise move them), report files."""
import json

import numpy as np
import pytest

from lsmetro_ros.reproduce import rlshs
from lsmetro_ros.verify import common as cm

KEYS = {'paper', 'metric', 'unit', 'paper_value', 'paper_method', 'lsmetro', 'crlb'}


@pytest.fixture(scope='module')
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp('rlshs') / 'report'
    rlshs.reproduce(out, seeds=1, quick=True, whatif_seeds=0)
    return out, json.loads((out / 'results.json').read_text())


def _row(res, metric):
    (r,) = [r for r in res['rows'] if r['metric'] == metric]
    return r


def test_report_files_and_row_schema(reproduced):
    out, res = reproduced
    for f in ('report.md', 'report.html', 'results.json', 'layout.png', 'sse_errors.png',
              'error_map.png', 'normalised_errors.png', 'table6.png'):
        assert (out / f).is_file(), f
    assert all(KEYS <= set(r) for r in res['rows'])
    # the reduced form computes every row (Fig. 11 too, from its quick MNCT run): a row
    # that says "not available" here is a broken step, not a missing input
    for r in res['rows']:
        assert r['paper_method'] is not None or r['lsmetro'] is not None, r
        assert not (r.get('note') or '').startswith('not available'), r
    t7 = _row(res, 'Table 7 SSE MPE, over 14 m (D1 and D2)')
    assert t7['paper_value'] == 0.117 and 0 < t7['lsmetro'] < 0.3 and t7['crlb'] > 0
    f11 = _row(res, 'Fig. 11 mean calibration error, rlshs-mnct, position 1')
    assert f11['paper_value'] == 0.014 and f11['paper_method'] > 0 and f11['lsmetro'] > 0
    t6 = _row(res, 'Table 6 transfer error ME, best-fit (SpatialAnalyzer)')
    assert 0 < t6['lsmetro'] < t6['paper_method']      # the paper's order: best-fit worst
    assert '| RLSHS | Table 7 SSE MPE' in (out / 'report.md').read_text()


def test_another_seed_gives_other_numbers(reproduced):
    _, res = reproduced
    run = rlshs.run_seed(2, cm.load_config('rlshs'), quick=True, calibrate=False)
    rows = {r.metric: r for r in rlshs.rows_from_runs([run])}
    # seed 2 draws other errors from the same distribution: the values move by more than
    # rounding (> 1 um; seed 1 vs 2: 30.3 vs 32.4 um best-fit transfer ME, 38.5 vs 21.7 um
    # SSE ME) but stay the same size (within 3x of each other)
    for m in ('Table 6 transfer error ME, best-fit (SpatialAnalyzer)',
              'Table 7 SSE ME, over 14 m (D1 and D2)'):
        for col in ('paper_method', 'lsmetro'):
            a, b = getattr(rows[m], col), _row(res, m)[col]
            assert abs(a - b) > 1e-3 and 1 / 3 < a / b < 3, (m, col, a, b)
    assert rows['Fig. 11 mean calibration error, rlshs-mnct, position 1'].note.startswith(
        'not available:')


def test_inflated_tracker_noise_moves_errors_up(reproduced):
    _, res = reproduced
    cfg = cm.load_config('rlshs')
    run = rlshs.run_seed(1, cfg, quick=True, tracker_noise_scale=3.0, calibrate=False)
    rows = {r.metric: r for r in rlshs.rows_from_runs([run])}
    for m in ('Table 6 transfer error ME, best-fit '
              '(SpatialAnalyzer)', 'Table 6 transfer error ME, proposed (RLSHS §4)'):
        base = _row(res, m)
        for col in ('paper_method', 'lsmetro'):
            ratio = getattr(rows[m], col) / base[col]
            assert 1.8 < ratio < 4.5, (m, col, ratio)
    # SSE: the base run used the calibrated T_ics_scanner, this one the true one; the ICS
    # pose noise dominates, so the errors still grow
    m = 'Table 7 SSE ME, over 14 m (D1 and D2)'
    for col in ('paper_method', 'lsmetro'):
        assert getattr(rows[m], col) > 1.5 * _row(res, m)[col], col
    # predicted sigmas scale with the noise as well: the chi-square stays consistent
    z = np.concatenate([rlshs._z(run.sse['lsmetro'])])
    assert np.sqrt(np.mean(z ** 2)) < 3.0
