"""Chen and iGPS reproductions, reduced: rows computed from runs, seeds move them."""
import numpy as np

from lsmetro_ros.verify import chen, igps
from lsmetro_ros.verify import common as cm


def test_chen_lengths_and_budget_computed():
    cfg = cm.load_config('chen')
    r1 = chen.run_seed(1, cfg, quick=True)
    assert set(r1['lsmetro']) == {'AB', 'AC', 'AD', 'AE'} == set(r1['scanner_only'])  # 3 stations
    rows = {r.metric: r for r in chen.rows_from_runs([r1], cfg)}
    b = rows['Eq. 16 total error budget (gear rim)']
    assert b.paper_value == 0.0963 and 0.09 < b.paper_method < 0.2 and b.lsmetro > 0.09
    ad = rows['Length AD (487.4985 mm) mean |error|, combined']
    assert ad.paper_method > 0 and ad.lsmetro > 0 and ad.crlb > 0
    assert rows['Length AF (2211.4268 mm) mean |error|, combined'].note.startswith(
        'not available:')
    assert rows['Ring gauge 500.125 mm error, combined (Chen §4, Fig. 12)'].note.startswith(
        'not available:')
    r3 = chen.run_seed(1, cfg, quick=True, noise_scale=4.0, fits=r1['fits'])
    # the tracker noise enters the combined method only (through the reference nests)
    assert r3['delta_T']['lsmetro'] > 1.5 * r1['delta_T']['lsmetro']
    assert r3['scanner_only'] == r1['scanner_only']
    # seed 2's tracker survey (its scans replaced by seed 1's to keep the test fast)
    r2 = chen.run_seed(2, cfg, quick=True, fits=r1['fits'])
    assert r2['lsmetro']['AD'] != r1['lsmetro']['AD']


def test_igps_alignment_rows_computed_and_seed_dependent():
    cfg = cm.load_config('igps')
    a = igps.run_seed(1, cfg, quick=True)
    b = igps.run_seed(2, cfg, quick=True, exp23=False)
    ra = {r.metric: r for r in igps.rows_from_runs([a])}
    rb = {r.metric: r for r in igps.rows_from_runs([b])}
    m = 'Table 1 alignment error 3D, mean'
    assert 0.01 < ra[m].lsmetro < 0.15 and ra[m].lsmetro != rb[m].lsmetro
    t2 = ra['Table 2 (Experiment I) M-A error avg']
    assert (t2.paper_method or 0) > 0 or t2.note.startswith('not available:')
    z = a['alignment']['lsmetro']['e3d'] / a['alignment']['lsmetro']['sigma3d']
    assert 0.5 < np.mean(z) < 3.0          # chi(3) has mean 1.6
    t4 = ra['Table 4 (Experiment II) chain floor (true T_ics_scanner) error avg']
    assert 0 < t4.lsmetro < 0.2 and a['exp23_lsmetro']['exp2'].size == 16
