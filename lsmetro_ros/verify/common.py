"""Shared pieces of the verification pipelines: result rows, configs, field builds from a cell.

A :class:`Row` is one headline number of a paper: the paper's value, ours with the paper's
method, ours with the project's method (``lsmetro``) and the CRLB where one applies, all in
``unit``.  A row that could not be computed carries ``None`` and a ``note`` starting with
``not available:`` naming what is missing; no number is ever filled in by hand.
"""
from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lsmetro_ros.core.plain import to_plain as _plain
from lsmetro_ros.errors import InputError
from lsmetro_ros.io import topics as tp
from lsmetro_ros.paths import config_dir

CONFIG_DIR = config_dir() / 'verify'

#: the commands whose report folders these are (io/outputs.py: each reuses only its own)
REPRODUCE_COMMAND = 'lsmetro reproduce'
DEMO_COMMAND = 'lsmetro demo'


@dataclass
class Row:
    """One headline number; values in ``unit`` (mm unless stated)."""

    paper: str
    metric: str
    paper_value: float | None
    paper_method: float | None = None
    lsmetro: float | None = None
    crlb: float | None = None
    unit: str = 'mm'
    note: str = ''
    detail: dict[str, Any] = field(default_factory=dict)

    def as_json(self) -> dict[str, Any]:
        """The row as plain JSON (None for a missing number)."""
        d = {'paper': self.paper, 'metric': self.metric, 'unit': self.unit,
             'paper_value': _num(self.paper_value), 'paper_method': _num(self.paper_method),
             'lsmetro': _num(self.lsmetro), 'crlb': _num(self.crlb)}
        if self.note:
            d['note'] = self.note
        if self.detail:
            d['detail'] = _plain(self.detail)
        return d


def _num(x):
    if x is None:
        return None
    x = float(x)
    return x if np.isfinite(x) else None




def missing(paper: str, metric: str, paper_value, what: str, unit: str = 'mm') -> Row:
    """A row that could not be computed: ``note = 'not available: <what>'``."""
    return Row(paper, metric, paper_value, None, None, None, unit, f'not available: {what}')


def load_config(name_or_path: str) -> dict[str, Any]:
    """A verification config: ``config/verify/<name>.yaml`` or a path."""
    from lsmetro_ros.io.configs import load_verify_config

    p = Path(name_or_path)
    if not p.suffix:
        p = CONFIG_DIR / f'{name_or_path}.yaml'
    if not p.is_file():
        raise InputError('config', f'a file in {CONFIG_DIR} or a path', str(name_or_path))
    return load_verify_config(p)   # unknown keys and wrong types refused by key path


def progress_printer(quiet: bool = False):
    """A ``say(str)`` that writes one line to stderr (nothing if ``quiet``)."""
    def say(msg: str) -> None:
        if not quiet:
            print(msg, file=sys.stderr, flush=True)
    return say


def seed_stats(values) -> dict[str, float]:
    """Mean, std and count over seeds of a list of numbers (None dropped)."""
    v = np.array([x for x in values if x is not None], dtype=np.float64)
    if v.size == 0:
        return {'mean': None, 'std': None, 'n': 0}
    return {'mean': float(v.mean()), 'std': float(v.std(ddof=1)) if v.size > 1 else 0.0,
            'n': int(v.size)}


# ------------------------------------------------------------------ scenario edits

def reduced_scenario(scenario, *, stations: int | None = None, viewpoints: int | None = None,
                     scans: int | None = None, dwell_s: float | None = None,
                     ics_scale: float | None = None):
    """A copy of a scenario with fewer AGV stations / viewpoints / scans per viewpoint,
    another dwell time (more
    or fewer ICS pose shots per scan) or the ICS nests spread ``ics_scale`` times wider
    about their centroid (the what-ifs of the report)."""
    from lsmetro_ros.sim.scenario import load_scenario

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    plan = dict(sc.plan)
    if stations is not None:
        plan['stations'] = list(plan['stations'])[:stations]
    if viewpoints is not None:
        plan['stations'] = [{**s, 'viewpoints': list(s['viewpoints'])[:viewpoints]}
                            for s in plan['stations']]
    if scans is not None:
        plan['stations'] = [{**s, 'viewpoints': [{**v, 'scans': min(int(scans), v['scans'])}
                                                 for v in s['viewpoints']]}
                            for s in plan['stations']]
    if dwell_s is not None:
        plan['timing'] = {**plan['timing'], 'dwell_s': float(dwell_s)}
    rig = dict(sc.rig)
    if ics_scale is not None:
        nests = rig['ics_nests']
        c = np.mean([x for _, x in nests], axis=0)
        rig['ics_nests'] = [(i, c + ics_scale * (np.asarray(x) - c)) for i, x in nests]
    return dataclasses.replace(sc, plan=plan, rig=rig)


# ------------------------------------------------------------------ field from a cell

def tracker_rows(events):
    """The ``/tracker/measurements`` events as one dict of (M,) arrays."""
    from lsmetro_ros.core import fieldbuild as fb
    return fb.rows_from_payloads([_payload(e) for e in events
                                  if _topic(e) == tp.TRACKER_MEASUREMENTS])


def _topic(e):
    return e.topic if hasattr(e, 'topic') else e[1]


def _payload(e):
    return e.payload if hasattr(e, 'payload') else e[2]


def bar_calibrations(certificates: dict, *, kind: str = 'gcp'):
    """:class:`~lsmetro_ros.core.fieldbuild.BarCalibration` of every certified bar."""
    from lsmetro_ros.core import fieldbuild as fb
    from lsmetro_ros.sim.scenario import KINDS

    return [fb.BarCalibration.from_nests(n, a['points'], a['distance_sigma_m'])
            for n, a in certificates['artifacts'].items()
            if a['certified'] and a['kind'] == KINDS[kind]]


def build_field_from_cell(cell, *, methods=None, sigma_scale: float = 1.0, progress=None):
    """Run the field builder (core/fieldbuild.py, all four methods by default) on a cell's
    survey, with the truth for the GCP errors and the CRLB.  Returns the ``FieldBuild``."""
    from lsmetro_ros.core import fieldbuild as fb

    meas = fb.measurements_from_rows(tracker_rows(cell.events('tracker')),
                                     sigma_scale=sigma_scale)
    T_true = np.array([cell.T_world[n] for n in meas.station_names])
    X_true = np.array([cell.targets[i]['xyz'] for i in meas.gcp_ids])
    return fb.build_field(meas, bar_calibrations(cell.certificates()),
                          methods=methods, truth=(T_true, X_true), progress=progress)


def field_of(build, method: str):
    """The ``io.extrinsics.Field`` of one method of a ``FieldBuild``."""
    from lsmetro_ros.io.extrinsics import Field, Station

    res = build.results[method]
    names = build.meas.station_names
    stations = {n: Station(n, res.T_world_tracker[k], res.cov_station[k])
                for k, n in enumerate(names)}
    gcps = {int(g): (res.X_world[i], res.cov_gcp[i]) for i, g in enumerate(build.meas.gcp_ids)}
    return Field(stations, gcps, datum=build.datum, method=method,
                 provenance={'method': method})


def station_poses(fld) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{frame: (T_world_frame, cov)}`` of an ``io.extrinsics.Field``."""
    return {k: (np.asarray(s.T_world_station, float), np.asarray(s.covariance, float))
            for k, s in fld.stations.items()}
