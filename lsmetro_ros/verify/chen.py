"""Chen et al. reproduced: lengths AB...AF scanner-only vs combined, and the eq. 16 budget.

Procedure per seed (``chen-lengths``: nests A...F and reference nests 101... on a wall, a
FARO Xi measuring every nest 3 times, the handheld MAXscan scanning the wall from 7
overlapping stations):

1. every ball (1.5 in) fitted in every scan (RLSHS §3.2 chain, core/sphere_fit.py);
   the balls are identified with the true scanner pose of the simulation (the operator's
   knowledge of which nest is which - not used in any estimate);
2. **scanner only** (Chen §3.2, the reference): station k registered onto station k-1 by
   the balls both see (Umeyama), chained into the frame of station 1 - the accumulating
   registration error the paper shows in Fig. 6 and 10(a);
3. **combined, paper's method** (Chen §2.3-2.4): each station mapped into the tracker frame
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
from lsmetro_ros.errors import DegenerateError
from lsmetro_ros.verify import common as cm

PAPER = 'Chen'
LENGTHS = {'AB': (1, 2, 127.7948), 'AC': (1, 3, 329.9191), 'AD': (1, 4, 487.4985),
           'AE': (1, 5, 1015.1636), 'AF': (1, 6, 2211.4268)}
BUDGET_PAPER_MM = 0.0963
DELTA_R_PAPER_M = 0.0816e-3


def _fits_per_scan(cell, events, *, radius, sigma, gate_m=0.01):
    """``{scan_id: {nest id: (centre_scanner, cov)}}`` labelled by the true scanner pose."""
    from lsmetro_ros.core.sphere_fit import fit_spheres

    truth_pose = {p['scan_id']: np.asarray(p['T']) for t, topic, p in
                  ((e.t_ns, e.topic, e.payload) for e in events)
                  if topic == '/sim/truth/scanner_pose'}
    nests = {i: np.asarray(r['xyz']) for i, r in cell.targets.items()
             if r['type'] == 'nest' and r.get('scan_ball')}
    ids = np.array(sorted(nests))
    P = np.array([nests[i] for i in ids])
    out = {}
    for e in events:
        if e.topic != '/scanner/points':
            continue
        sid = int(e.payload['scan_id'])
        c = e.payload['cloud']
        xyz = np.stack([c['x'], c['y'], c['z']], axis=1).astype(np.float64)
        try:
            fits = fit_spheres(xyz, nominal_radius=radius, known_radius=True, sigma=sigma,
                               seed=sid)
        except DegenerateError:
            fits = []
        got = {}
        for f in fits:
            w = transform_points(truth_pose[sid], f.centre[None])[0]
            d = np.linalg.norm(P - w, axis=1)
            j = int(np.argmin(d))
            if d[j] <= gate_m and int(ids[j]) not in got:
                got[int(ids[j])] = (np.asarray(f.centre), np.asarray(f.cov_centre))
        out[sid] = got
    return out


def _tracker_points(events):
    """``{target id: (mean xyz (3,), cov (3, 3) of the mean)}`` of the tracker survey."""
    rows = cm.tracker_rows(events)
    out = {}
    for tid in np.unique(rows['target_id']):
        m = rows['target_id'] == tid
        x = np.stack([rows['x'][m], rows['y'][m], rows['z'][m]], axis=1)
        C = np.zeros((m.sum(), 3, 3))
        for a, b in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)):
            key = 'cov_' + 'xyz'[a] + 'xyz'[b]
            C[:, a, b] = C[:, b, a] = rows[key][m]
        from lsmetro_ros.core.fusion import fuse_points
        out[int(tid)] = fuse_points(x, C)
    return out


def _lengths(coords: dict) -> dict[str, float]:
    return {n: float(np.linalg.norm(coords[a] - coords[b])) for n, (a, b, _) in LENGTHS.items()
            if a in coords and b in coords}


def scanner_only(fits: dict) -> dict[int, np.ndarray]:
    """Nest coordinates in station 1's frame by chained pairwise registrations."""
    from lsmetro_ros.core.registration import rigid_transform

    sids = sorted(fits)
    T = {sids[0]: np.eye(4)}
    coords = {i: c for i, (c, _) in fits[sids[0]].items()}
    for prev, cur in zip(sids[:-1], sids[1:], strict=True):
        common = sorted(set(fits[prev]) & set(fits[cur]))
        if len(common) < 3:
            raise DegenerateError(f'stations {prev} and {cur} share {len(common)} balls (< 3)')
        pb = np.array([fits[cur][i][0] for i in common])
        pa = np.array([fits[prev][i][0] for i in common])
        T[cur] = T[prev] @ rigid_transform(pb, pa)
        for i, (c, _) in fits[cur].items():
            coords.setdefault(i, transform_points(T[cur], c[None])[0])
    return coords


def combined(fits: dict, tracker: dict, *, method: str, ref_ids) -> tuple[dict, dict, float]:
    """Nest coordinates in the tracker frame via the reference nests of each station.

    method ``chen`` (7-parameter similarity, views averaged) or ``lsmetro`` (weighted rigid,
    views fused).  Returns ``(coords {id: (3,)}, cov {id: (3, 3)} or {}, transformation RMS
    error at the reference nests (m))``.
    """
    from lsmetro_ros.core.fusion import fuse_points
    from lsmetro_ros.core.registration import weighted_rigid
    from lsmetro_ros.core.se3 import point_covariance_from_pose
    from lsmetro_ros.core.similarity import chen_similarity

    views: dict[int, list] = {}
    resid = []
    for sid in sorted(fits):
        f = fits[sid]
        refs = [i for i in sorted(f) if i in ref_ids and i in tracker]
        if len(refs) < 3:
            continue
        pl = np.array([f[i][0] for i in refs])
        pw = np.array([tracker[i][0] for i in refs])
        if method == 'chen':
            r = chen_similarity(pl, pw, start='umeyama')
            for i, (c, _) in f.items():
                views.setdefault(i, []).append((r.scale * r.R @ c + r.t, None))
            resid.append(pw - (r.scale * pl @ r.R.T + r.t))
        else:
            r = weighted_rigid(pl, pw, cov_b=np.array([f[i][1] for i in refs]),
                               cov_a=np.array([tracker[i][1] for i in refs]))
            for i, (c, C) in f.items():
                cw = transform_points(r.T_a_b, c[None])[0]
                Cw = point_covariance_from_pose(r.T_a_b, r.cov, c[None], C)[0]
                views.setdefault(i, []).append((cw, Cw))
            resid.append(r.residuals_a)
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
             fits: dict | None = None, say=None) -> dict[str, Any]:
    """One repetition: lengths by the three ways, transformation errors, predicted sigmas.

    quick : the first 3 of the 7 scanner stations (AB, AC, AD only).

    fits : the ball fits of a previous run of the same seed (``out['fits']``): the scans do
    not depend on the tracker noise, so a noise what-if can reuse them.
    """
    from lsmetro_ros.sim.cell import Cell

    say = say or (lambda m: None)
    c = cfg.get('lengths', {})
    grid = c.get('grid_spacing_m_quick' if quick else 'grid_spacing_m')
    scen = cm.reduced_scenario('chen-lengths', stations=3) if quick else 'chen-lengths'
    cell = Cell(scen, seed=seed, grid_spacing_m=grid, tracker_noise_scale=noise_scale)
    events = cell.events()
    radius = float(c.get('ball_diameter_mm', 38.1)) * 5e-4
    if fits is None:
        fits = _fits_per_scan(cell, events, radius=radius,
                              sigma=float(c.get('scanner_sigma_mm', 0.025)) * 1e-3)
    say(f'seed {seed}: {sum(len(v) for v in fits.values())} ball views in {len(fits)} stations')
    tracker = _tracker_points(events)
    refs = {i for i, r in cell.targets.items() if r['artifact'] == 'references'}
    out: dict[str, Any] = {'seed': seed}
    out['scanner_only'] = _lengths(scanner_only(fits))
    cc, _, rms_c = combined(fits, tracker, method='chen', ref_ids=refs)
    cl, covl, rms_l = combined(fits, tracker, method='lsmetro', ref_ids=refs)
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


def rows_from_runs(runs, cfg: dict) -> list[cm.Row]:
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
                                'paper_method column: chained scanner registrations',
                           detail={'seeds': len(runs), 'std': cm.seed_stats(so)['std']}))
        rows.append(cm.Row(PAPER, f'Length {n} ({std_mm} mm) mean |error|, combined', None,
                           cm.seed_stats(ch)['mean'], cm.seed_stats(ls)['mean'],
                           cm.seed_stats(sg)['mean'],
                           note='paper: Fig. 8-10(b) (plotted); CRLB column: expected |error| '
                                'at the predicted sigma',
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
    rows.append(cm.missing(PAPER, 'Ring gauge 500.125 mm error, combined (Chen §4, Fig. 12)',
                           None, 'ring-gauge scenario (not among the built-in scenarios)'))
    return rows


def reproduce(out_dir, *, seeds: int = 5, quick: bool = False, config: str = 'chen',
              first_seed: int = 1, noise_scale: float = 1.0, say=None):
    """Run the Chen reproduction and write the report; returns ``(rows, runs)``."""
    from lsmetro_ros.report import figures as fg
    from lsmetro_ros.report.writer import write_report

    cfg = cm.load_config(config)
    runs = [run_seed(s, cfg, quick=quick, noise_scale=noise_scale, say=say)
            for s in range(first_seed, first_seed + seeds)]
    rows = rows_from_runs(runs, cfg)

    def figures(d):
        names = list(LENGTHS)
        series = {}
        for m, lab in (('scanner_only', 'scanner only'), ('chen', "combined, Chen's method"),
                       ('lsmetro', 'combined, lsmetro')):
            series[lab] = [float(np.mean([abs(r[m][n] - LENGTHS[n][2] * 1e-3) for r in runs
                                          if n in r[m]])) * 1e3 if any(n in r[m] for r in runs)
                           else None for n in names]
        fg.bars(d / 'lengths.png', names, series, ylabel='mean |error| (mm)',
                title='Chen: length errors, scanner only vs combined')
        return [('lengths.png', 'Mean absolute length errors over the seeds (Chen Fig. 9-10)')]

    write_report(out_dir, title='Chen et al. reproduced in simulation', rows=rows,
                 sections=[('Procedure', __doc__.split('\n\n', 1)[1])], figures=figures,
                 method='lsmetro reproduce chen',
                 extra={'paper': PAPER, 'seeds': list(range(first_seed, first_seed + seeds)),
                        'runs': cm._plain([{k: v for k, v in r.items() if k != 'fits'}
                                           for r in runs])})
    return rows, runs


def lengths_test(*, bag=None, scenario='chen-lengths', seed: int = 1, config: str = 'chen',
                 mpe_limit_mm: float | None = None, progress=None) -> dict[str, Any]:
    """``lsmetro verify lengths``: every combined (lsmetro) length error <= the MPE."""
    from lsmetro_ros.errors import InputError

    if bag is not None or scenario not in (None, 'chen-lengths'):
        raise InputError('--bag/--scenario', 'the built-in chen-lengths run in memory (this test '
                         'simulates its own run)', bag or scenario)
    cfg = cm.load_config(config)
    lim = float(mpe_limit_mm if mpe_limit_mm is not None else
                cfg.get('lengths', {}).get('mpe_limit_mm', 0.1))
    r = run_seed(seed, cfg, say=progress)
    errs = {n: (r['lsmetro'][n] - LENGTHS[n][2] * 1e-3) * 1e3 for n in LENGTHS
            if n in r['lsmetro']}
    so = {n: (r['scanner_only'][n] - LENGTHS[n][2] * 1e-3) * 1e3 for n in LENGTHS
          if n in r['scanner_only']}
    ok = bool(errs) and all(abs(e) <= lim for e in errs.values())
    return {'test': 'lengths', 'procedure': __doc__.split('\n\n')[1],
            'criterion': f'every combined-method length error <= {lim:.3f} mm', 'passed': ok,
            'results': {'mpe_mm': max(abs(e) for e in errs.values()) if errs else None,
                        'combined_error_mm': errs, 'scanner_only_error_mm': so,
                        'sigma_mm': {k: v * 1e3 for k, v in r['sigma_lsmetro'].items()}}}
