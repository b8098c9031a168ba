"""Observability of an estimate: is every direction of the result determined by its data?

Every estimator of the package calls one of these before it returns, and refuses a
poorly determined result with :class:`~lsmetro_ros.errors.PoorlyDetermined`, whose message
names the direction (in the result's frame) and what data would fix it:

* :func:`observability` -- the condition of an information matrix (correlation form) and the
  unknowns of its weakest eigenvector;
* :func:`check_pose_sigma` -- the largest sigma of a 6x6 pose covariance (REP 103 order,
  translation m then rotation rad) in translation and in rotation against the method's
  limits, naming the eigenvector's direction;
* :func:`check_sigma` -- the same for a point (3x3).

docs/calibration.md lists the limits of every method.
"""
from __future__ import annotations

import numpy as np

from lsmetro_ros.errors import PoorlyDetermined

__all__ = ['describe_direction', 'weakest_direction', 'observability', 'check_pose_sigma',
           'check_sigma']


_AXES = ('x', 'y', 'z')


def describe_direction(v, kind: str, frame: str = '') -> str:
    """'translation along z' / 'rotation about the y axis' / '... along (0.71, 0.71, 0)'
    for a unit 3-vector ``v`` (``kind`` 'translation' or 'rotation')."""
    v = np.asarray(v, float)
    v = v / max(np.linalg.norm(v), 1e-300)
    k = int(np.argmax(np.abs(v)))
    where = f' of the {frame} frame' if frame else ''
    if abs(v[k]) > 0.9:
        ax = _AXES[k]
        return (f'translation along {ax}{where}' if kind == 'translation'
                else f'rotation about the {ax} axis{where}')
    vs = '(' + ', '.join(f'{c:.2f}' for c in v) + ')'
    return (f'translation along {vs}{where}' if kind == 'translation'
            else f'rotation about {vs}{where}')


def weakest_direction(H, labels) -> tuple[str, float]:
    """('the combination of ... is undetermined', condition) of an information matrix ``H``
    (correlation form): the unknowns (``labels``) of its weakest eigenvector."""
    H = np.asarray(H, float)
    D = np.sqrt(np.maximum(np.diag(H), 1e-300))
    ev, V = np.linalg.eigh(H / np.outer(D, D))
    cond = float(ev[-1] / max(ev[0], 1e-300))
    v = V[:, 0] / D
    v = v / np.linalg.norm(v)
    top = np.argsort(-np.abs(v))[:3]
    names = ', '.join(f'{labels[i]}' for i in top if abs(v[i]) > 0.2)
    return f'the combination of {names} is undetermined', cond


def observability(H, labels, *, max_condition: float, what: str, remedy: str) -> float:
    """The condition of the information matrix ``H`` (correlation form); above
    ``max_condition`` PoorlyDetermined naming the unknowns of its weakest eigenvector
    (``labels``: one name per unknown)."""
    direction, cond = weakest_direction(H, labels)
    if cond > max_condition:
        raise PoorlyDetermined(what, direction, remedy,
                               detail=f'condition {cond:.3g} > {max_condition:.3g}')
    return cond


def check_pose_sigma(cov, *, what: str, frame: str, max_sigma_translation: float,
                     max_sigma_rotation: float, remedy: str, result=None) -> None:
    """Refuse a 6x6 pose covariance (REP 103 order) whose largest sigma in translation (m)
    or rotation (rad) passes its limit: PoorlyDetermined naming the direction (the
    eigenvector of that 3x3 block), the sigma and the limit; ``result`` rides along for
    ``--accept-poorly-determined``."""
    C = np.asarray(cov, float)
    if not np.all(np.isfinite(C)):
        raise PoorlyDetermined(what, 'every direction (non-finite covariance)', remedy,
                               result=result)
    parts = []
    for kind, sl, lim, unit, f in (('translation', slice(0, 3), max_sigma_translation, 'mm',
                                    1e3), ('rotation', slice(3, 6), max_sigma_rotation, 'deg',
                                           np.degrees(1.0))):
        ev, V = np.linalg.eigh(C[sl, sl])
        s = float(np.sqrt(max(ev[-1], 0.0)))
        if s > lim:
            parts.append(f'{describe_direction(V[:, -1], kind, frame)} '
                         f'(sigma {s * f:.3g} {unit} > {lim * f:.3g} {unit})')
    if parts:
        raise PoorlyDetermined(what, '; '.join(parts), remedy, result=result)


def check_sigma(cov, *, what: str, frame: str, max_sigma: float, remedy: str,
                kind: str = 'translation', result=None) -> None:
    """Refuse a 3x3 position covariance whose largest sigma passes ``max_sigma`` (m)."""
    C = np.asarray(cov, float)
    if not np.all(np.isfinite(C)):
        raise PoorlyDetermined(what, 'every direction (non-finite covariance)', remedy,
                               result=result)
    ev, V = np.linalg.eigh(C)
    s = float(np.sqrt(max(ev[-1], 0.0)))
    if s > max_sigma:
        raise PoorlyDetermined(what, f'{describe_direction(V[:, -1], kind, frame)}', remedy,
                               detail=f'sigma {s * 1e3:.3g} mm > {max_sigma * 1e3:.3g} mm',
                               result=result)
