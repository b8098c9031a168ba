"""Calibration runs for the reproductions, through core/calibration.py.

:func:`rlshs_calibrations` simulates the ``rlshs-mnct`` run of a seed and calibrates it with
``conventional``, ``rlshs-mnct`` and ``lsmetro``.  Returns ``({method: (T_ics_scanner 4x4,
cov 6x6, report)}, notes)``; each report carries core/calibration's report plus
``per_position_mm`` (``position1..3``: the paper's mean calibration error, RLSHS Fig. 11).
A method that fails is left out with a note naming the error.
"""
from __future__ import annotations

from lsmetro_ros.errors import LsmetroError
from lsmetro_ros.verify import common as cm

MNCT_METHODS = ('conventional', 'rlshs-mnct', 'lsmetro')


def rlshs_calibrations(seed: int, cfg: dict, say, *, tracker_noise_scale: float = 1.0,
                       quick: bool = False) -> tuple[dict, list[str]]:
    """The MNCT calibrations of one seed by each method, and a note per method that failed."""
    from lsmetro_ros.core import calibration as ca
    from lsmetro_ros.sim.cell import Cell

    c = cfg.get('calibration', {})
    grid = c.get('grid_spacing_m_quick' if quick else 'grid_spacing_m')
    scen = cm.reduced_scenario('rlshs-mnct', scans=1) if quick else 'rlshs-mnct'
    cell = Cell(scen, seed=seed, grid_spacing_m=grid,
                tracker_noise_scale=tracker_noise_scale)
    try:
        data = ca.mnct_data_from_events(cell.events(), cell.certificates())
    except LsmetroError as e:
        return {}, [f'not available: calibration run of seed {seed}: {e}']
    truth = cell.truth()
    out, notes = {}, []
    for m in MNCT_METHODS:
        try:
            r = ca.calibrate_mnct(data, m, truth=truth)
        except LsmetroError as e:
            notes.append(f'not available: calibration {m} (seed {seed}): {e}')
            continue
        rep = dict(r.report)
        per = rep.get('calibration_error_mm', {}).get('per_position', [])
        rep['per_position_mm'] = {f'position{k + 1}': v for k, v in enumerate(per)}
        out[m] = (r.T_ics_scanner, r.cov, rep)
        say(f'  calibration {m}: mean error {rep["calibration_error_mm"]["mean"]:.4f} mm, '
            f'crlb_ratio {rep.get("crlb_ratio", float("nan")):.2f}')
    return out, notes
