"""Chen et al. reproduced: lengths AB...AF scanner-only vs combined, and the eq. 16 budget.

Procedure per seed (``chen-lengths``: nests A...F and reference nests 101... on a wall, a
FARO Xi measuring every nest 3 times, the handheld MAXscan scanning the wall from 7
overlapping stations):

1. every ball (1.5 in) fitted in every scan (RLSHS §3.2 chain, core/sphere_fit.py);
   the balls are identified with the true scanner pose of the simulation (the operator's
   knowledge of which nest is which - not used in any estimate);
2. **scanner only** (Chen §3.2, the reference): the MAXscan alone, one continuous scan along
   the wall that positions its frames on the RRTs pasted on the wall (sim/selfpos.py: every
   frame fitted onto the target model built by the frames before it, so the error grows
   along the chain, Fig. 6 and 10(a)); each ball's points placed by the frames that
   acquired them;
3. **combined, paper's method** (Chen §2.3-2.4): every station a scan of its own (its own
   self-positioning over the station's 0.7 m, so a short chain), mapped into the tracker frame
   by Chen's 7-parameter similarity (improved Gauss-Newton, eq. 1-7) on the reference
   nests the tracker measured; a nest seen from several stations averaged;
4. **combined, lsmetro**: each station by the covariance-weighted rigid registration (errors
   in both point sets, core/registration.weighted_rigid), views fused with covariance weights
   (Chen eq. 12-14), the predicted sigma of each length from first-order propagation;
5. lengths A-B ... A-F against the standard values (Chen Table 1); per length the mean |error|
   over seeds (the paper repeats 10 times).

The error budget (eq. 16-18): Delta_w = the tracker's ADM spec at 0.560 m (eq. 17, from the
instrument file), Delta_s = the scanner's accuracy spec (eq. 18), Delta_p = 0, Delta_T =
the transformation error measured here (the paper neglects it), Delta_R = the paper's NURBS
reconstruction error 0.0816 mm (not simulated: no surface reconstruction here).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from lsmetro_ros.core import verify as vf
from lsmetro_ros.core.se3 import transform_points
from lsmetro_ros.reproduce.chen_ring import RING_METRIC, ring_rows, ring_seed
from lsmetro_ros.reproduce.chen_stations import (
    PAPER,
    SelfPositioned,
    fits_per_scan,
    local_fits,
    placed_centre,
    scans,
    selfpos_rng,
    station_maps,
    tracker_points,
)
from lsmetro_ros.verify import common as cm

__all__ = [
    'BUDGET_PAPER_MM', 'DELTA_R_PAPER_M', 'LENGTHS', 'PAPER', 'RING_METRIC', 'SelfPositioned',
    'combined', 'lengths_test', 'local_fits', 'reproduce', 'ring_rows', 'ring_seed',
    'rows_from_runs', 'run_seed', 'scanner_only', 'station_maps',
]

LENGTHS = {'AB': (1, 2, 127.7948), 'AC': (1, 3, 329.9191), 'AD': (1, 4, 487.4985),
           'AE': (1, 5, 1015.1636), 'AF': (1, 6, 2211.4268)}
BUDGET_PAPER_MM = 0.0963
DELTA_R_PAPER_M = 0.0816e-3


def _lengths(coords: dict) -> dict[str, float]:
    return {n: float(np.linalg.norm(coords[a] - coords[b])) for n, (a, b, _) in LENGTHS.items()
            if a in coords and b in coords}


def scanner_only(fits: dict, spos: SelfPositioned) -> dict[int, np.ndarray]:
    """Nest coordinates of the scanner alone: every ball placed by the continuous scan's
    self-positioning (its model frame), a ball seen from several stations averaged."""
    seen: dict[int, list] = {}
    for sid, f in fits.items():
        T = spos.truth[sid]
        for i, (c, _, pts) in f.items():
            seen.setdefault(i, []).append(placed_centre(
                transform_points(T, c[None])[0], transform_points(T, pts), spos.model))
    return {i: np.mean(v, axis=0) for i, v in seen.items()}


def combined(fits: dict, tracker: dict, *, method: str, ref_ids) -> tuple[dict, dict, float]:
    """Nest coordinates in the tracker frame via the reference nests of each station.

    method ``chen`` (7-parameter similarity, views averaged) or ``lsmetro`` (weighted rigid,
    views fused).  Returns ``(coords {id: (3,)}, cov {id: (3, 3)} or {}, transformation RMS
    error at the reference nests (m))``.
    """
    from lsmetro_ros.core.fusion import fuse_points
    from lsmetro_ros.core.se3 import point_covariance_from_pose

    views: dict[int, list] = {}
    resid = []
    for sid, (fmap, reg, res) in station_maps(fits, tracker, method=method,
                                              ref_ids=ref_ids).items():
        for i, (c, C) in fits[sid].items():
            if reg is None:
                views.setdefault(i, []).append((fmap(c[None])[0], None))
            else:
                Cw = point_covariance_from_pose(reg.T_a_b, reg.cov, c[None], C)[0]
                views.setdefault(i, []).append((fmap(c[None])[0], Cw))
        resid.append(res)
    coords, covs = {}, {}
    for i, v in views.items():
        if method == 'chen':
            coords[i] = np.mean([x for x, _ in v], axis=0)
        else:
            coords[i], covs[i] = fuse_points(np.array([x for x, _ in v]),
                                             np.array([c for _, c in v]))
    rms = float(np.sqrt(np.mean(np.concatenate(resid) ** 2) * 3)) if resid else float('nan')
    return coords, covs, rms


def run_seed(seed: int, cfg: dict, *, quick: bool = False, noise_scale: float = 1.0,
             selfpos_scale: float = 1.0, fits: dict | None = None, say=None
             ) -> dict[str, Any]:
    """One repetition: lengths by the three ways, transformation errors, predicted sigmas.

    quick : the first 3 of the 7 scanner stations (AB, AC, AD, AE).

    noise_scale / selfpos_scale : what-ifs: the tracker's noise, the scanner's RRT
    observation noise (self-positioning) times this.

    fits : the ball fits of a previous run of the same seed (``out['fits']``): the scans do
    not depend on the tracker or self-positioning noise, so a what-if can reuse them.
    """
    from lsmetro_ros.sim.cell import Cell

    say = say or (lambda m: None)
    c = cfg.get('lengths', {})
    grid = c.get('grid_spacing_m_quick' if quick else 'grid_spacing_m')
    scen = cm.reduced_scenario('chen-lengths', stations=3) if quick else 'chen-lengths'
    cell = Cell(scen, seed=seed, grid_spacing_m=grid, tracker_noise_scale=noise_scale)
    events = cell.events() if fits is None else cell.events('tracker') + cell.events('truth')
    radius = float(c.get('ball_diameter_mm', 38.1)) * 5e-4
    if fits is None:
        fits = fits_per_scan(cell, events, radius=radius,
                             sigma=float(c.get('scanner_sigma_mm', 0.025)) * 1e-3)
    say(f'seed {seed}: {sum(len(v) for v in fits.values())} ball views in {len(fits)} stations')
    truth_pose, _ = scans([e for e in events if e.topic == '/sim/truth/scanner_pose'])
    spos = SelfPositioned(cell, truth_pose, selfpos_rng(seed), sigma_scale=selfpos_scale)
    tracker = tracker_points(events)
    refs = {i for i, r in cell.targets.items() if r['artifact'] == 'references'}
    out: dict[str, Any] = {'seed': seed}
    out['scanner_only'] = _lengths(scanner_only(fits, spos))
    lf = local_fits(fits, spos)
    cc, _, rms_c = combined(lf, tracker, method='chen', ref_ids=refs)
    cl, covl, rms_l = combined(lf, tracker, method='lsmetro', ref_ids=refs)
    out['chen'], out['lsmetro'] = _lengths(cc), _lengths(cl)
    true = {i: np.asarray(cell.targets[i]['xyz']) for i in range(1, 7)}
    out['delta_T'] = {'chen': float(np.sqrt(np.mean([np.sum((cc[i] - true[i]) ** 2)
                                                     for i in true if i in cc]))),
                      'lsmetro': float(np.sqrt(np.mean([np.sum((cl[i] - true[i]) ** 2)
                                                        for i in true if i in cl])))}
    out['registration_rms'] = {'chen': rms_c, 'lsmetro': rms_l}
    sig = {}
    for n, (a, b, _) in LENGTHS.items():
        if a in cl and b in cl:
            C = np.zeros((6, 6))
            C[:3, :3], C[3:, 3:] = covl[a], covl[b]
            sig[n] = vf.distance_sigma(cl[a], cl[b], C)[1]
    out['sigma_lsmetro'] = sig
    out['true'] = _lengths(true)
    out['fits'] = fits
    return out


def rows_from_runs(runs, cfg: dict, ring_runs=None) -> list[cm.Row]:
    """The Chen report's rows (lengths, ring gauge, eq. 16 budget) from the seeds' runs."""
    rows = []
    for n, (_, _, std_mm) in LENGTHS.items():
        ref = std_mm * 1e-3
        so = [abs(r['scanner_only'][n] - ref) * 1e3 for r in runs if n in r['scanner_only']]
        ch = [abs(r['chen'][n] - ref) * 1e3 for r in runs if n in r['chen']]
        ls = [abs(r['lsmetro'][n] - ref) * 1e3 for r in runs if n in r['lsmetro']]
        sg = [r['sigma_lsmetro'][n] * 1e3 * np.sqrt(2 / np.pi) for r in runs
              if n in r['sigma_lsmetro']]
        if not (so or ch or ls):
            for how in ('scanner only', 'combined'):
                rows.append(cm.missing(PAPER, f'Length {n} ({std_mm} mm) mean |error|, {how}',
                                       None, 'both nests not scanned in this run (reduced '
                                       'plan)'))
            continue
        rows.append(cm.Row(PAPER, f'Length {n} ({std_mm} mm) mean |error|, scanner only', None,
                           cm.seed_stats(so)['mean'], None, None,
                           note='paper: Fig. 6 / 10(a) (plotted, no numbers in the text); '
                                'paper_method column: the MAXscan alone, its frames '
                                'self-positioned on the RRTs (sim/selfpos.py)',
                           detail={'seeds': len(runs), 'std': cm.seed_stats(so)['std']}))
        rows.append(cm.Row(PAPER, f'Length {n} ({std_mm} mm) mean |error|, combined', None,
                           cm.seed_stats(ch)['mean'], cm.seed_stats(ls)['mean'],
                           cm.seed_stats(sg)['mean'],
                           note='paper: Fig. 8-10(b) (plotted); CRLB column: expected |error| '
                                'at the predicted sigma (ball fits + tracker; the self-'
                                'positioning within a station is not in it)',
                           detail={'seeds': len(runs)}))
    c = cfg.get('lengths', {})
    dw = vf.tracker_adm_error(0.560, a_m=float(c.get('adm_const_um', 10.0)) * 1e-6,
                              b_m_per_m=float(c.get('adm_per_m_um', 1.1)) * 1e-6)
    ds = float(c.get('scanner_accuracy_mm', 0.05)) * 1e-3
    vals = {}
    for m in ('chen', 'lsmetro'):
        dT = float(np.mean([r['delta_T'][m] for r in runs]))
        vals[m] = vf.chen_error_budget(delta_w=dw, delta_s=ds, delta_T=dT,
                                       delta_R=DELTA_R_PAPER_M)
    rows.append(cm.Row(PAPER, 'Eq. 16 total error budget (gear rim)', BUDGET_PAPER_MM,
                       vals['chen']['total'] * 1e3, vals['lsmetro']['total'] * 1e3, None,
                       note='Delta_T measured here (RMS nest error of the combined method); '
                            'Delta_R = the paper\'s 0.0816 mm (NURBS not simulated)',
                       detail={k: {kk: vv * 1e3 for kk, vv in v.items()} for k, v in
                               vals.items()}))
    rows.append(cm.Row(PAPER, 'Eq. 16 term Delta_T (transformation error, measured)', None,
                       vals['chen']['delta_T'] * 1e3, vals['lsmetro']['delta_T'] * 1e3, None,
                       note='the paper neglects it (after fusion)'))
    rows.extend(ring_rows(ring_runs or []))
    return rows


def reproduce(out_dir, *, seeds: int = 5, quick: bool = False, config: str = 'chen',
              first_seed: int = 1, noise_scale: float = 1.0, selfpos_scale: float = 1.0,
              say=None, force: bool = False):
    """Run the Chen reproduction (lengths and ring gauge) and write the report; returns
    ``(rows, runs, ring_runs)``."""
    from lsmetro_ros.report import figures as fg
    from lsmetro_ros.report.writer import write_report

    cfg = cm.load_config(config)
    seed_list = list(range(first_seed, first_seed + seeds))
    runs = [run_seed(s, cfg, quick=quick, noise_scale=noise_scale,
                     selfpos_scale=selfpos_scale, say=say) for s in seed_list]
    ring_runs = [ring_seed(s, cfg, quick=quick, noise_scale=noise_scale,
                           selfpos_scale=selfpos_scale, say=say) for s in seed_list]
    rows = rows_from_runs(runs, cfg, ring_runs)
    methods = (('scanner_only', 'scanner only (self-positioning)'),
               ('chen', "combined, Chen's method"), ('lsmetro', 'combined, lsmetro'))

    def figures(d):
        plt = fg._plt()
        names = list(LENGTHS)
        series = {}
        for m, lab in methods:
            series[lab] = [float(np.mean([abs(r[m][n] - LENGTHS[n][2] * 1e-3) for r in runs
                                          if n in r[m]])) * 1e3 if any(n in r[m] for r in runs)
                           else None for n in names]
        fg.bars(d / 'lengths.png', names, series, ylabel='mean |error| (mm)',
                title='Chen: length errors, scanner only vs combined')
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        L = [LENGTHS[n][2] for n in names]
        for lab, v in series.items():
            ok = [i for i, x in enumerate(v) if x is not None]
            ax.plot([L[i] for i in ok], [v[i] * 1e3 for i in ok], 'o-', label=lab)
        ax.set_xlabel('standard length (mm)')
        ax.set_ylabel('mean |error| over seeds (um)')
        ax.set_title('Length error against length (Chen Fig. 6, 10)')
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(d / 'length_growth.png', dpi=110)
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        az = np.arange(180) * 2.0 + 1.0
        for m, lab in methods:
            ax.plot(az, ring_runs[0][m]['profile'] * 1e6, label=lab, lw=1.2)
        ax.set_xlabel('azimuth about the fitted axis (deg)')
        ax.set_ylabel('radial deviation from the fitted cylinder (um)')
        ax.set_title(f'Ring gauge 500.125 mm bore, seed {seed_list[0]} (Chen Fig. 12)')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(d / 'ring_profile.png', dpi=110)
        plt.close(fig)
        e = {lab: [(r[m]['diameter'] - r['true_diameter']) * 1e3 for r in ring_runs]
             for m, lab in methods}
        fg.bars(d / 'ring.png', list(e), {'mean |error|': [float(np.mean(np.abs(v)))
                                                            for v in e.values()]},
                ylabel='mm', title='Ring gauge diameter: mean |error| over the seeds')
        return [('lengths.png', 'Mean absolute length errors over the seeds (Chen Fig. 9-10)'),
                ('length_growth.png', 'The same against the length: the scanner-only error '
                 'grows along the self-positioning chain'),
                ('ring.png', 'Ring gauge bore diameter, mean |error| over the seeds '
                 '(Chen Fig. 12)'),
                ('ring_profile.png', 'Radial deviations of the bore points (median per 2 deg) '
                 'from each fitted cylinder, first seed')]

    ring_doc = ring_seed.__doc__.split('\n\n')[1]
    write_report(out_dir, title='Chen et al. reproduced in simulation', rows=rows,
                 sections=[('Procedure', __doc__.split('\n\n', 1)[1]),
                           ('Ring gauge (chen-ring)', ring_doc)],
                 figures=figures, method='lsmetro reproduce chen',
                 command=cm.REPRODUCE_COMMAND, force=force,
                 extra={'paper': PAPER, 'seeds': seed_list,
                        'runs': cm._plain([{k: v for k, v in r.items() if k != 'fits'}
                                           for r in runs]),
                        'ring_runs': cm._plain([
                            {k: ({kk: vv for kk, vv in v.items() if kk != 'profile'}
                                 if isinstance(v, dict) else v)
                             for k, v in r.items() if k != 'cache'} for r in ring_runs])})
    return rows, runs, ring_runs


def lengths_test(*, bag=None, scenario='chen-lengths', seed: int = 1, config: str = 'chen',
                 mpe_limit_mm: float | None = None, progress=None) -> dict[str, Any]:
    """``lsmetro verify lengths``: every combined (lsmetro) length error and the combined ring
    gauge diameter error <= the MPE.  ``--scenario chen-lengths`` (default) runs both,
    ``chen-ring`` the ring gauge only."""
    from lsmetro_ros.errors import InputError

    if bag is not None or scenario not in (None, 'chen-lengths', 'chen-ring'):
        raise InputError('--bag/--scenario', 'the built-in chen-lengths or chen-ring run in '
                         'memory (this test simulates its own run)', bag or scenario)
    cfg = cm.load_config(config)
    lim = float(mpe_limit_mm if mpe_limit_mm is not None else
                cfg.get('lengths', {}).get('mpe_limit_mm', 0.1))
    lim_ring = float(mpe_limit_mm if mpe_limit_mm is not None else
                     cfg.get('ring', {}).get('mpe_limit_mm', 0.1))
    results: dict[str, Any] = {}
    ok = True
    crit = []
    if scenario != 'chen-ring':
        r = run_seed(seed, cfg, say=progress)
        errs = {n: (r['lsmetro'][n] - LENGTHS[n][2] * 1e-3) * 1e3 for n in LENGTHS
                if n in r['lsmetro']}
        so = {n: (r['scanner_only'][n] - LENGTHS[n][2] * 1e-3) * 1e3 for n in LENGTHS
              if n in r['scanner_only']}
        ok = bool(errs) and all(abs(e) <= lim for e in errs.values())
        crit.append(f'every combined-method length error <= {lim:.3f} mm')
        results.update({'mpe_mm': max(abs(e) for e in errs.values()) if errs else None,
                        'combined_error_mm': errs, 'scanner_only_error_mm': so,
                        'sigma_mm': {k: v * 1e3 for k, v in r['sigma_lsmetro'].items()}})
    g = ring_seed(seed, cfg, say=progress)
    ring = {m: (g[m]['diameter'] - g['true_diameter']) * 1e3
            for m in ('scanner_only', 'chen', 'lsmetro')}
    ok = ok and abs(ring['lsmetro']) <= lim_ring
    crit.append(f'combined ring gauge diameter error <= {lim_ring:.3f} mm')
    results.update({'ring_diameter_error_mm': ring['lsmetro'],
                    'ring_diameter_mm': g['lsmetro']['diameter'] * 1e3,
                    'ring_error_mm': ring,
                    'ring_roundness_mm': {m: g[m]['roundness'] * 1e3 for m in ring}})
    ring_proc = ring_seed.__doc__.split('\n\n')[1].split('  quick:')[0]
    procedure = ' '.join((__doc__.split('\n\n')[1] + ' Ring gauge (chen-ring): ' +
                          ring_proc).split())
    return {'test': 'lengths', 'procedure': procedure,
            'criterion': '; '.join(crit), 'passed': ok, 'results': results}
