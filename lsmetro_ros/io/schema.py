"""Strict, typed reading of the package's YAML files (one reader for every file format).

Every file validator (scenario, instrument, calibration, field, verify config, node graph,
certificates) reads through :class:`Reader`, so that every problem is one
:class:`~lsmetro_ros.errors.FileFormatError` naming the file, the key path
(``gcps[0].covariance``) and what was expected.  The rules (docs/interfaces.md,
"File schemas"):

* an unknown key is refused, naming its path (a misspelt key would otherwise be ignored);
* every value has a checked type (a number is never a string, a boolean never a number);
* lists are indexed in key paths: ``artifacts[2].elements[0].xyz``;
* YAML aliases may not expand to more than :data:`MAX_ALIAS_NODES` nodes (a "billion
  laughs" file is refused while it is parsed, in milliseconds), and recursive aliases are
  refused (:class:`BoundedSafeLoader`);
* a value quoted in a message is cut to a few dozen characters.

PyYAML's SafeLoader is kept (a maintained parser); only its composer is wrapped, because no
maintained YAML library for Python bounds alias expansion (ruamel.yaml does not either).
"""
from __future__ import annotations

import reprlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from yaml.composer import ComposerError
from yaml.nodes import MappingNode, SequenceNode

from lsmetro_ros.errors import FileFormatError, InputError

#: the most nodes that YAML aliases may add to a document when it is expanded (a field file
#: of 1000 GCPs has about 15 000 nodes in all; a billion-laughs file ~1e9)
MAX_ALIAS_NODES = 100_000

_MISSING = object()
_repr = reprlib.Repr()
_repr.maxstring, _repr.maxother, _repr.maxlist, _repr.maxdict, _repr.maxlevel = 40, 40, 6, 4, 2


class Text(str):
    """A string that a message quotes as it is (``got shape (3, 4)``, not ``'shape (3, 4)'``)."""

    def __repr__(self) -> str:
        return str(self)


def short_repr(v: Any) -> str:
    """``repr(v)`` cut to a few dozen characters (a message never expands a huge value)."""
    if isinstance(v, Text):
        return str(v)[:80]
    if isinstance(v, np.ndarray):
        v = v.tolist()
    return _repr.repr(v)


# ----------------------------------------------------------------------------- loading
class _AliasBound:
    """The composer step of :class:`BoundedSafeLoader` (a mixin before a Composer)."""

    max_alias_nodes = MAX_ALIAS_NODES

    def _init_bound(self) -> None:
        self._sizes: dict[int, int] = {}
        self._alias_nodes = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            node = super().compose_node(parent, index)
            n = self._sizes.get(id(node))
            if n is None:
                raise ComposerError(None, None, f'alias *{event.anchor} refers to a node that '
                                    'contains it (a recursive structure)', event.start_mark)
            self._alias_nodes += n
            if self._alias_nodes > self.max_alias_nodes:
                raise ComposerError(None, None, 'aliases expand to more than '
                                    f'{self.max_alias_nodes} nodes (an alias bomb?)',
                                    event.start_mark)
            return node
        node = super().compose_node(parent, index)
        if isinstance(node, SequenceNode):
            n = 1 + sum(self._sizes.get(id(c), 1) for c in node.value)
        elif isinstance(node, MappingNode):
            n = 1 + sum(self._sizes.get(id(k), 1) + self._sizes.get(id(v), 1)
                        for k, v in node.value)
        else:
            n = 1
        self._sizes[id(node)] = n
        return node


class BoundedSafeLoader(_AliasBound, yaml.SafeLoader):
    """``yaml.SafeLoader`` that counts, while composing, the nodes each alias stands for.

    A node's expanded size is 1 + the expanded sizes of its children (an alias counts as
    the whole node it refers to).  When the nodes added through aliases pass
    :data:`MAX_ALIAS_NODES`, composing stops with a ``ComposerError``: the work done is
    proportional to the file's length, never to its expansion.
    """

    def __init__(self, stream):
        super().__init__(stream)
        self._init_bound()


try:
    from yaml._yaml import CParser
except ImportError:     # PyYAML without libyaml: the pure-Python loader
    CParser = None

if CParser is not None:
    class BoundedCSafeLoader(_AliasBound, yaml.composer.Composer, CParser,
                             yaml.constructor.SafeConstructor, yaml.resolver.Resolver):
        """:class:`BoundedSafeLoader` on libyaml's C parser (events from C, nodes composed
        in Python with the bound): about 5x faster than the pure-Python loader."""

        def __init__(self, stream):
            CParser.__init__(self, stream)
            yaml.composer.Composer.__init__(self)
            yaml.constructor.SafeConstructor.__init__(self)
            yaml.resolver.Resolver.__init__(self)
            self._init_bound()

    _LOADER: type = BoundedCSafeLoader
else:
    _LOADER = BoundedSafeLoader


def parse_yaml(text: str, path: object = '<string>') -> Any:
    """Parse YAML ``text`` with :class:`BoundedSafeLoader`; any problem raises
    :class:`FileFormatError` naming ``path`` and the line."""
    try:
        return yaml.load(text, Loader=_LOADER)  # a SafeLoader
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        what = e.problem or e.context or 'syntax error'
        raise FileFormatError(path, f'not valid YAML{where}: {what}') from None
    except yaml.YAMLError as e:
        raise FileFormatError(path, f'not valid YAML: {str(e).splitlines()[0]}') from None
    except RecursionError:
        raise FileFormatError(path, 'not valid YAML: nested too deeply') from None


# ----------------------------------------------------------------------------- key paths
def join(key: str | None, sub: str | int) -> str:
    """The key path of ``sub`` inside ``key``: ``join('gcps', 0) == 'gcps[0]'``,
    ``join('gcps[0]', 'xyz') == 'gcps[0].xyz'``."""
    if isinstance(sub, int):
        return f'{key or ""}[{sub}]'
    return f'{key}.{sub}' if key else str(sub)


def _leaf(key: str) -> str:
    return key.rsplit('.', 1)[-1]


# ----------------------------------------------------------------------------- the reader
class Reader:
    """Typed access to a parsed YAML mapping; every failure raises
    ``FileFormatError(path, 'expected ...', key_path)``.

    The typed getters take the mapping ``d`` and the full key path ``key`` of the value
    (its last component is looked up in ``d``), so that messages name the whole path.
    """

    def __init__(self, path):
        self.path = Path(str(path))

    # --- failures
    def fail(self, key, expected, got=_MISSING):
        """Raise FileFormatError at ``key``: ``expected <expected>[, got <got>]``."""
        if got is _MISSING or (got is None and 'missing' in str(expected)):
            msg = f'expected {expected}'
        else:
            msg = f'expected {expected}, got {short_repr(got)}'
        raise FileFormatError(self.path, msg, key)

    def _get(self, d, key, default):
        if not isinstance(d, dict):
            return default
        v = d.get(_leaf(key), _MISSING)
        return default if v is _MISSING or v is None else v

    # --- structure
    def only(self, d, key, allowed: Iterable[str]) -> dict:
        """Refuse any key of mapping ``d`` (at path ``key``) outside ``allowed``."""
        if not isinstance(d, dict):
            self.fail(key, 'a mapping', d)
        allowed = set(allowed)
        for k in d:
            if k not in allowed:
                raise FileFormatError(self.path, 'unknown key (allowed here: '
                                      f'{", ".join(sorted(allowed))})', join(key, str(k)))
        return d

    def mapping(self, d, key, *, required=True, allowed: Iterable[str] | None = None,
                non_empty=False) -> dict:
        """The mapping at ``key`` (``{}`` if absent and not required); ``allowed``: its only
        keys; ``non_empty``: an explicitly empty mapping is refused."""
        v = self._get(d, key, None)
        if v is None:
            if required:
                self.fail(key, 'a mapping (missing)')
            return {}
        if not isinstance(v, dict):
            self.fail(key, 'a mapping', v)
        if non_empty and not v:
            self.fail(key, 'a non-empty mapping', v)
        if allowed is not None:
            self.only(v, key, allowed)
        return v

    def items(self, d, key, *, required=True, non_empty=False) -> list:
        """The list at ``key`` (``[]`` if absent and not required)."""
        v = self._get(d, key, None)
        if v is None:
            if required:
                self.fail(key, 'a list (missing)')
            return []
        if not isinstance(v, list):
            self.fail(key, 'a list', v)
        if non_empty and not v:
            self.fail(key, 'a non-empty list', v)
        return v

    # --- scalars
    def number(self, d, key, *, default=None, min=None, max=None, positive=False) -> float:
        """A finite real number (not a boolean, not a string)."""
        v = self._get(d, key, default)
        if v is None:
            self.fail(key, 'a number (missing)')
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(key, 'a number', v)
        v = float(v)
        if not np.isfinite(v):
            self.fail(key, 'a finite number', v)
        if positive and v <= 0:
            self.fail(key, 'a positive number', v)
        if min is not None and v < min:
            self.fail(key, f'a number >= {min}', v)
        if max is not None and v > max:
            self.fail(key, f'a number <= {max}', v)
        return v

    def optional_number(self, d, key, **kw) -> float | None:
        """:meth:`number`, or None when the key is absent or ``null``."""
        return None if self._get(d, key, None) is None else self.number(d, key, **kw)

    def integer(self, d, key, *, default=None, min=None, max=None) -> int:
        """An integer (not a boolean, not a float)."""
        v = self._get(d, key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(key, 'an integer' + (' (missing)' if v is None else ''), v)
        if min is not None and v < min:
            self.fail(key, f'an integer >= {min}', v)
        if max is not None and v > max:
            self.fail(key, f'an integer <= {max}', v)
        return int(v)

    def string(self, d, key, *, default=None, choices=None) -> str:
        """A string (optionally one of ``choices``)."""
        v = self._get(d, key, default)
        if not isinstance(v, str):
            self.fail(key, 'a string' + (' (missing)' if v is None else ''), v)
        if choices is not None and v not in choices:
            self.fail(key, f'one of {list(choices)}', v)
        return v

    def boolean(self, d, key, *, default=None) -> bool:
        """``true`` or ``false`` (not a string, not a number)."""
        v = self._get(d, key, default)
        if not isinstance(v, bool):
            self.fail(key, 'true or false' + (' (missing)' if v is None else ''), v)
        return v

    # --- arrays
    def vector(self, d, key, n=3, *, default=None, unit=False) -> np.ndarray:
        """A list of ``n`` finite numbers; ``unit``: normalised (a zero vector is refused)."""
        v = self._get(d, key, default)
        if v is None:
            self.fail(key, f'a list of {n} numbers (missing)')
        arr = self._numeric(v, key, f'a list of {n} numbers')
        if arr.shape != (n,) or not np.all(np.isfinite(arr)):
            self.fail(key, f'a list of {n} finite numbers', v)
        if unit:
            nrm = np.linalg.norm(arr)
            if nrm < 1e-12:
                self.fail(key, 'a non-zero direction', v)
            arr = arr / nrm
        return arr

    def _numeric(self, v, key, what) -> np.ndarray:
        # booleans and strings are not numbers, whatever numpy would make of them
        def bad(x):
            if isinstance(x, list):
                return any(bad(y) for y in x)
            return isinstance(x, bool) or not isinstance(x, (int, float))
        if not isinstance(v, list) or bad(v):
            self.fail(key, what, v)
        try:
            return np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError):   # ragged nesting
            self.fail(key, what, v)

    def matrix(self, d, key, shape, *, what=None) -> np.ndarray:
        """A finite numeric matrix of ``shape`` (``what``: its name in messages)."""
        what = what or f'a {shape[0]}x{shape[1]} matrix of numbers'
        v = self._get(d, key, None)
        if v is None:
            self.fail(key, f'{what} (missing)')
        arr = self._numeric(v, key, what)
        if arr.shape != tuple(shape):
            self.fail(key, what, Text(f'shape {arr.shape}'))
        if not np.all(np.isfinite(arr)):
            self.fail(key, f'{what} without NaN or infinity')
        return arr

    def covariance(self, d, key, n) -> np.ndarray:
        """A symmetric positive semi-definite ``n x n`` matrix."""
        cov = self.matrix(d, key, (n, n))
        scale = max(1.0, float(np.abs(cov).max()))
        if np.abs(cov - cov.T).max() > 1e-12 * scale:
            self.fail(key, f'a symmetric {n}x{n} covariance')
        if np.linalg.eigvalsh(cov).min() < -1e-12 * scale:
            self.fail(key, f'a positive semi-definite {n}x{n} covariance')
        return cov

    def rigid(self, d, key) -> np.ndarray:
        """A 4x4 rigid transform (rotation orthonormal to 1e-6, last row 0 0 0 1)."""
        from lsmetro_ros.core.se3 import check_transform

        T = self.matrix(d, key, (4, 4), what='a 4x4 rigid transform')
        try:
            return check_transform(T, _leaf(key))
        except InputError as e:
            self.fail(key, f'a 4x4 rigid transform ({e.expected})', Text(str(e.got)))

    def pose(self, d, key, *, default=None) -> np.ndarray:
        """A pose ``{xyz: [..], rpy_deg: [..]}`` or ``{matrix: 4x4[, orthonormalize: true]}``."""
        from lsmetro_ros.core.se3 import check_transform

        v = self._get(d, key, default)
        if v is None:
            self.fail(key, 'a pose {xyz: [..], rpy_deg: [..]} or {matrix: 4x4} (missing)')
        if not isinstance(v, dict):
            self.fail(key, 'a pose mapping {xyz, rpy_deg} or {matrix}', v)
        if 'matrix' in v:
            self.only(v, key, ('matrix', 'orthonormalize'))
            ortho = self.boolean(v, join(key, 'orthonormalize'), default=False)
            T = self.matrix(v, join(key, 'matrix'), (4, 4), what='a 4x4 rigid transform')
            try:
                if ortho:
                    # a matrix printed with few decimals: project onto SO(3) (<= 1e-3 off)
                    U, _, Vt = np.linalg.svd(T[:3, :3])
                    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
                    if np.abs(R - T[:3, :3]).max() > 1e-3:
                        raise InputError('matrix', 'a rotation to 1e-3', 'a larger deviation')
                    T = T.copy()
                    T[:3, :3] = R
                return check_transform(T, 'matrix', tol=1e-5)
            except InputError as e:
                self.fail(join(key, 'matrix'), 'a 4x4 rigid transform', Text(str(e)))
        if 'orthonormalize' in v:
            self.fail(join(key, 'orthonormalize'), 'only beside a matrix')
        self.only(v, key, ('xyz', 'rpy_deg'))
        xyz = self.vector(v, join(key, 'xyz'), default=[0.0, 0.0, 0.0])
        rpy = self.vector(v, join(key, 'rpy_deg'), default=[0.0, 0.0, 0.0])
        return pose_from_xyz_rpy(xyz, rpy)

    # --- whole documents
    def header(self, data, expected_format: str, version: int = 1) -> dict:
        """Check that ``data`` is a mapping with ``format: expected_format`` and
        ``version: version``; returns it."""
        if not isinstance(data, dict):
            self.fail(None, f'a {expected_format} file (a mapping at the top level)',
                      type(data).__name__)
        if data.get('format') != expected_format:
            self.fail('format', repr(expected_format), data.get('format'))
        if data.get('version') != version:
            self.fail('version', f'{version} (the version this software reads)',
                      data.get('version'))
        return data

    def check(self, value, spec: Spec, key: str | None = None) -> Any:
        """Validate ``value`` against a declarative :data:`Spec`; returns ``value``."""
        return _check(self, value, spec, key)


def pose_from_xyz_rpy(xyz, rpy_deg) -> np.ndarray:
    """4x4 from a translation (m) and roll, pitch, yaw (deg): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    from scipy.spatial.transform import Rotation

    from lsmetro_ros.core.se3 import make_transform

    R = Rotation.from_euler('ZYX', np.asarray(rpy_deg, float)[::-1], degrees=True).as_matrix()
    return make_transform(R, xyz)


# ----------------------------------------------------------------------------- declarative
@dataclass(frozen=True)
class Num:
    """A finite number, optionally bounded."""

    min: float | None = None
    max: float | None = None
    positive: bool = False


@dataclass(frozen=True)
class Int:
    """An integer, optionally bounded."""

    min: int | None = None
    max: int | None = None


@dataclass(frozen=True)
class Str:
    """A string, optionally one of ``choices``."""

    choices: tuple[str, ...] | None = None


@dataclass(frozen=True)
class Bool:
    """``true`` or ``false``."""


@dataclass(frozen=True)
class Null:
    """``null``."""


@dataclass(frozen=True)
class Free:
    """Any value (free-form information: provenance, residuals, notes)."""


@dataclass(frozen=True)
class Seq:
    """A list whose items each match ``item``."""

    item: Any
    min_len: int = 0
    max_len: int | None = None


@dataclass(frozen=True)
class Map:
    """A mapping with the keys of ``fields`` only (those in ``required`` must be there);
    ``values``: instead, any key, each value matching this spec."""

    fields: Mapping[str, Any] = field(default_factory=dict)
    required: tuple[str, ...] = ()
    values: Any = None


@dataclass(frozen=True)
class AnyOf:
    """One of several specs (the first that matches)."""

    options: tuple[Any, ...]
    what: str


Spec = Num | Int | Str | Bool | Null | Free | Seq | Map | AnyOf


def _check(rd: Reader, v, spec, key):
    if isinstance(spec, Free):
        return v
    if isinstance(spec, Null):
        if v is not None:
            rd.fail(key, 'null', v)
        return v
    if isinstance(spec, Map):
        if not isinstance(v, dict):
            rd.fail(key, 'a mapping', v)
        for r in spec.required:
            if r not in v:
                rd.fail(join(key, r), 'a value (missing)')
        for k, x in v.items():
            sub = spec.fields.get(k) if isinstance(k, str) else None
            sub = spec.values if sub is None else sub
            if sub is None:
                allowed = ', '.join(sorted(spec.fields)) or '(none)'
                raise FileFormatError(rd.path, f'unknown key (allowed here: {allowed})',
                                      join(key, str(k)))
            _check(rd, x, sub, join(key, k))
        return v
    if isinstance(spec, Seq):
        if not isinstance(v, list):
            rd.fail(key, 'a list', v)
        if len(v) < spec.min_len or (spec.max_len is not None and len(v) > spec.max_len):
            n = (f'{spec.min_len}' if spec.max_len == spec.min_len else
                 f'at least {spec.min_len}' if spec.max_len is None else
                 f'{spec.min_len} to {spec.max_len}')
            rd.fail(key, f'a list of {n} items', v)
        for i, x in enumerate(v):
            _check(rd, x, spec.item, join(key, i))
        return v
    if isinstance(spec, AnyOf):
        for o in spec.options:
            try:
                return _check(rd, v, o, key)
            except FileFormatError:
                continue
        rd.fail(key, spec.what, v)
    holder = {'v': v}
    if isinstance(spec, Num):
        _at(rd, key, lambda: rd.number(holder, 'v', min=spec.min, max=spec.max,
                                       positive=spec.positive))
    elif isinstance(spec, Int):
        _at(rd, key, lambda: rd.integer(holder, 'v', min=spec.min, max=spec.max))
    elif isinstance(spec, Str):
        _at(rd, key, lambda: rd.string(holder, 'v', choices=spec.choices))
    elif isinstance(spec, Bool):
        _at(rd, key, lambda: rd.boolean(holder, 'v'))
    else:
        raise TypeError(f'not a schema spec: {spec!r} (at {key})')
    return v


def _at(rd: Reader, key, fn):
    """Run a typed getter on a one-value holder, re-raising with the real key path."""
    try:
        return fn()
    except FileFormatError as e:
        raise FileFormatError(rd.path, e.problem, key) from None
