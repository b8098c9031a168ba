"""Chen and iGPS reproductions, reduced: rows computed from runs, seeds move them."""
import numpy as np

from lsmetro_ros.reproduce import chen, igps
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
    assert rows['Length AD (487.4985 mm) mean |error|, scanner only'].paper_method > 0
    assert rows['Length AF (2211.4268 mm) mean |error|, combined'].note.startswith(
        'not available:')
    assert rows[f'{chen.RING_METRIC}, combined'].note.startswith('not available:')
    r3 = chen.run_seed(1, cfg, quick=True, noise_scale=4.0, fits=r1['fits'])
    # the tracker noise enters the combined method only (through the reference nests)
    assert r3['delta_T']['lsmetro'] > r1['delta_T']['lsmetro']
    assert r3['scanner_only'] == r1['scanner_only']
    # ... and dominates it when the self-positioning drift is switched (nearly) off
    q1, q4 = (chen.run_seed(1, cfg, quick=True, noise_scale=k, selfpos_scale=1e-3,
                            fits=r1['fits']) for k in (1.0, 4.0))
    assert q4['delta_T']['lsmetro'] > 2.5 * q1['delta_T']['lsmetro']
    # the RRT noise of the self-positioning moves the scanner-only lengths (4x: ~4x the drift)
    r4 = chen.run_seed(1, cfg, quick=True, selfpos_scale=4.0, fits=r1['fits'])
    e1, e4 = ([abs(r['scanner_only'][n] - r['true'][n]) for n in r1['true'] if n in
               r['scanner_only']] for r in (r1, r4))
    assert np.mean(e4) > 2.0 * np.mean(e1)
    # seed 2's tracker survey and self-positioning (its scans replaced by seed 1's: fast)
    r2 = chen.run_seed(2, cfg, quick=True, fits=r1['fits'])
    # the combined length moves by more than rounding (seed 1 vs 2: 0.86 um) and both stay
    # within 5 um of the true length (0.63, 0.23 um off); the scanner-only chain moves by
    # far more (1.6 mm: seed 2's self-positioning on seed 1's scans)
    ad = r1['true']['AD']
    assert abs(r2['lsmetro']['AD'] - r1['lsmetro']['AD']) > 1e-7
    assert abs(r1['lsmetro']['AD'] - ad) < 5e-6 and abs(r2['lsmetro']['AD'] - ad) < 5e-6
    assert abs(r2['scanner_only']['AD'] - r1['scanner_only']['AD']) > 1e-6


def test_chen_ring_gauge_rows_computed(tmp_path):
    cfg = cm.load_config('chen')
    g1 = chen.ring_seed(1, cfg, quick=True)
    d0 = g1['true_diameter']
    for m in ('scanner_only', 'chen', 'lsmetro'):
        assert abs(g1[m]['diameter'] - d0) < 1e-4 and g1[m]['n'] > 1000
    rows = {r.metric: r for r in chen.ring_rows([g1])}
    so, co = rows[f'{chen.RING_METRIC}, scanner only'], rows[f'{chen.RING_METRIC}, combined']
    assert so.paper_method > 0 and co.paper_method > 0 and co.lsmetro > 0
    g2 = chen.ring_seed(2, cfg, quick=True, cache=g1['cache'])
    # another seed moves the diameter by more than rounding (seed 1 vs 2: 0.86 um); 4x the
    # self-positioning noise moves it by ~20 um, scanner only and combined alike (within-
    # station chains): the moves stay > 5 um
    assert abs(g2['lsmetro']['diameter'] - g1['lsmetro']['diameter']) > 1e-7
    g4 = chen.ring_seed(1, cfg, quick=True, selfpos_scale=4.0, cache=g1['cache'])
    assert abs(g4['scanner_only']['diameter'] - g1['scanner_only']['diameter']) > 5e-6
    assert abs(g4['lsmetro']['diameter'] - g1['lsmetro']['diameter']) > 5e-6
    # a ring 0.5 mm smaller (the nominal kept for the crop): the fit follows the geometry
    src = (cm.CONFIG_DIR.parent / 'scenarios' / 'chen-ring.yaml').read_text()
    assert 'diameter_m: 0.500125' in src
    (tmp_path / 'ring.yaml').write_text(src.replace('diameter_m: 0.500125',
                                                    'diameter_m: 0.499625'))
    gs = chen.ring_seed(1, cfg, quick=True, scenario=str(tmp_path / 'ring.yaml'))
    for m in ('scanner_only', 'lsmetro'):
        assert abs(gs[m]['diameter'] - (g1[m]['diameter'] - 0.5e-3)) < 3e-5


def test_igps_alignment_rows_computed_and_seed_dependent():
    cfg = cm.load_config('igps')
    a = igps.run_seed(1, cfg, quick=True)
    b = igps.run_seed(2, cfg, quick=True, exp23=False)
    ra = {r.metric: r for r in igps.rows_from_runs([a])}
    rb = {r.metric: r for r in igps.rows_from_runs([b])}
    m = 'Table 1 alignment error 3D, mean'
    # seed 2 moves the alignment error by more than rounding (0.0549 vs 0.0555 mm)
    assert 0.01 < ra[m].lsmetro < 0.15 and abs(ra[m].lsmetro - rb[m].lsmetro) > 1e-4
    # the quick form's calibration run has 2 viewpoints, fewer than M-A needs: the row must
    # say so (M-A, M-B and lsmetro on the full igps-cal run: test_calib_igps.py)
    t2 = ra['Table 2 (Experiment I) M-A error avg']
    assert t2.paper_method is None and t2.lsmetro is None
    assert t2.note.startswith('not available:') and 'need >= 3' in t2.note, t2.note
    z = a['alignment']['lsmetro']['e3d'] / a['alignment']['lsmetro']['sigma3d']
    assert 0.5 < np.mean(z) < 3.0          # chi(3) has mean 1.6
    t4 = ra['Table 4 (Experiment II) chain floor (true T_ics_scanner) error avg']
    assert 0 < t4.lsmetro < 0.2 and a['exp23_lsmetro']['exp2'].size == 16
