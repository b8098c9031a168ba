"""Chen reproduction, the ring gauge (Chen §4, Fig. 12): the bore diameter of the 500.125 mm
ring scanner only and combined (scenario ``chen-ring``)."""
from __future__ import annotations

from typing import Any

import numpy as np

from lsmetro_ros.core.se3 import transform_points
from lsmetro_ros.reproduce.chen_stations import (
    PAPER,
    SelfPositioned,
    artifact_T,
    fits_per_scan,
    local_fits,
    scans,
    selfpos_rng,
    station_maps,
    tracker_points,
)
from lsmetro_ros.verify import common as cm


def _bore_mask(cell, points_world, *, crop_m: float) -> np.ndarray:
    """(N,) bool: the bore points of a globalized cloud, within ``crop_m`` of the nominal bore
    surface and 5 mm clear of its two edges (the operator's crop on the nominal ring)."""
    o = cell.scenario.options['ring']
    T = artifact_T(cell, o['artifact'])
    q = transform_points(np.linalg.inv(T), points_world)
    rho = np.hypot(q[:, 0], q[:, 1])
    r0 = float(o['diameter_mm']) * 5e-4
    h = float(o['height_m'])
    return (np.abs(rho - r0) < crop_m) & (q[:, 2] < -0.005) & (q[:, 2] > -h + 0.005)


def _bore_points(cell, points_world, *, crop_m: float) -> np.ndarray:
    return points_world[_bore_mask(cell, points_world, crop_m=crop_m)]


def _fit_bore(cell, points_world):
    """The cylinder fit and its radial deviation profile: (180,) median residual (m) per 2 deg
    of azimuth about the fitted axis (NaN where a bin is empty)."""
    from lsmetro_ros.core.cylinder_fit import fit_cylinder

    o = cell.scenario.options['ring']
    T = artifact_T(cell, o['artifact'])
    f = fit_cylinder(points_world, axis0=T[:3, 2], centre0=T[:3, 3],
                     radius0=float(o['diameter_mm']) * 5e-4)
    q = (points_world[f.inliers] - f.centre) @ T[:3, :3]
    az = np.rad2deg(np.arctan2(q[:, 1], q[:, 0])) % 360.0
    b = np.minimum((az // 2).astype(int), 179)
    prof = np.full(180, np.nan)
    res = f.residuals[f.inliers]
    for k in np.unique(b):
        prof[k] = np.median(res[b == k])
    return f, prof


def ring_seed(seed: int, cfg: dict, *, quick: bool = False, noise_scale: float = 1.0,
              selfpos_scale: float = 1.0, scenario='chen-ring', cache: dict | None = None,
              say=None) -> dict[str, Any]:
    """One repetition of the ring gauge: the bore diameter scanner only and combined.

    Scanner only: the bore points of all stations placed by one continuous scan's
    self-positioning around the ring; combined: each station's points (its own
    self-positioned scan) mapped into the tracker frame by its reference nests (Chen's
    similarity, or the weighted rigid registration for lsmetro); then one cylinder fitted to
    the bore points (core/cylinder_fit.py).  quick: 3 of the 6 stations (half the bore).

    cache : ``out['cache']`` of a previous run of the same seed (the scans and ball fits; a
    what-if on the tracker or self-positioning noise reuses them).
    """
    from lsmetro_ros.sim.cell import Cell

    say = say or (lambda m: None)
    c = cfg.get('ring', {})
    grid = c.get('grid_spacing_m_quick' if quick else 'grid_spacing_m')
    scen = cm.reduced_scenario(scenario, stations=3) if quick else scenario
    cell = Cell(scen, seed=seed, grid_spacing_m=grid, tracker_noise_scale=noise_scale)
    events = cell.events() if cache is None else cell.events('tracker')
    if cache is None:
        truth_pose, clouds = scans(events)
        lc = cfg.get('lengths', {})
        fits = fits_per_scan(cell, events,
                             radius=float(lc.get('ball_diameter_mm', 38.1)) * 5e-4,
                             sigma=float(lc.get('scanner_sigma_mm', 0.025)) * 1e-3)
        crop = float(c.get('crop_mm', 3.0)) * 1e-3
        # the bore region, cropped once with the true pose (the crop, a few mm, is far wider
        # than any registration error; the final crop below is on the estimated points)
        bore = {sid: xyz[_bore_mask(cell, transform_points(truth_pose[sid], xyz),
                                    crop_m=2 * crop)] for sid, xyz in clouds.items()}
        cache = {'truth_pose': truth_pose, 'fits': fits, 'bore': bore}
    truth_pose, fits, bore = cache['truth_pose'], cache['fits'], cache['bore']
    say(f'ring seed {seed}: {sum(len(v) for v in bore.values())} bore points, '
        f'{sum(len(v) for v in fits.values())} ball views in {len(fits)} stations')
    crop = float(c.get('crop_mm', 3.0)) * 1e-3
    spos = SelfPositioned(cell, truth_pose, selfpos_rng(seed), sigma_scale=selfpos_scale)
    d_true = float(cell.scenario.options['ring']['diameter_mm']) * 1e-3
    out: dict[str, Any] = {'seed': seed, 'true_diameter': d_true}
    pts = np.vstack([spos.model(transform_points(truth_pose[s], bore[s])) for s in bore])
    f, prof = _fit_bore(cell, _bore_points(cell, pts, crop_m=crop))
    out['scanner_only'] = {'diameter': f.diameter, 'roundness': f.roundness,
                           'n': f.n_inliers, 'profile': prof}
    tracker = tracker_points(events)
    refs = {i for i, r in cell.targets.items() if r['artifact'] == 'references'}
    lf = local_fits(fits, spos)
    for m in ('chen', 'lsmetro'):
        maps = station_maps(lf, tracker, method=m, ref_ids=refs)
        pts = np.vstack([maps[s][0](spos.local(s, bore[s])) for s in bore if s in maps])
        f, prof = _fit_bore(cell, _bore_points(cell, pts, crop_m=crop))
        out[m] = {'diameter': f.diameter, 'roundness': f.roundness, 'n': f.n_inliers,
                  'sigma_fit': 2 * f.sigma_radius, 'stations': len(maps), 'profile': prof}
    out['cache'] = cache
    return out


RING_METRIC = 'Ring gauge 500.125 mm diameter mean |error|'


def ring_rows(ring_runs) -> list[cm.Row]:
    """The ring gauge rows (Chen §4, Fig. 12: plotted, no numbers in the text)."""
    if not ring_runs:
        return [cm.missing(PAPER, f'{RING_METRIC}, {how}', None, 'ring gauge not run')
                for how in ('scanner only', 'combined')]
    e = {m: [abs(r[m]['diameter'] - r['true_diameter']) * 1e3 for r in ring_runs]
         for m in ('scanner_only', 'chen', 'lsmetro')}
    # form error seen in the bore: peak-to-valley of the median radial deviation per 2 deg
    # (the raw points' peak-to-valley, ``roundness``, is dominated by the point noise)
    rnd = {m: cm.seed_stats([float(np.nanmax(r[m]['profile']) - np.nanmin(r[m]['profile']))
                             * 1e3 for r in ring_runs])['mean'] for m in e}
    n = len(ring_runs)
    return [
        cm.Row(PAPER, f'{RING_METRIC}, scanner only', None, cm.seed_stats(e['scanner_only'])
               ['mean'], None, None,
               note='paper: Fig. 12 (plotted, no numbers in the text); bore diameter of a '
                    'cylinder fitted to the bore points, the MAXscan self-positioned around '
                    'the ring',
               detail={'seeds': n, 'std': cm.seed_stats(e['scanner_only'])['std'],
                       'form_pv_mm': rnd['scanner_only']}),
        cm.Row(PAPER, f'{RING_METRIC}, combined', None, cm.seed_stats(e['chen'])['mean'],
               cm.seed_stats(e['lsmetro'])['mean'], None,
               note='paper: Fig. 12 (plotted); each station tied to the tracker by its '
                    'reference nests (paper: 7-parameter similarity; lsmetro: weighted rigid), '
                    'one cylinder fitted to all bore points',
               detail={'seeds': n, 'std_chen': cm.seed_stats(e['chen'])['std'],
                       'std_lsmetro': cm.seed_stats(e['lsmetro'])['std'],
                       'form_pv_mm': {k: rnd[k] for k in ('chen', 'lsmetro')}}),
    ]
