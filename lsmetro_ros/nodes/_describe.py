"""The parameters of every node, from their descriptors: Markdown tables for docs/ros.md.

(A private module so that ``lsmetro run --list``, which lists the public modules of
lsmetro_ros.nodes, does not take it for a node.)

::

    python -m lsmetro_ros.nodes._describe                    # print every node's table
    python -m lsmetro_ros.nodes._describe --write docs/ros.md   # refresh the tables there
    python -m lsmetro_ros.nodes._describe --check docs/ros.md   # exit 1 if they differ

In docs/ros.md each table sits between ``<!-- parameters: NODE -->`` and
``<!-- end parameters -->``; the text around them is left alone.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import re
import sys
from pathlib import Path

from rclpy.parameter import Parameter

from lsmetro_ros.errors import FileFormatError
from lsmetro_ros.nodes import _common as C

_BLOCK = re.compile(r'(<!-- parameters: (\w+) -->\n)(.*?)(<!-- end parameters -->)', re.S)


def node_names() -> list[str]:
    """The runnable nodes: the modules of lsmetro_ros.nodes with a ``main``."""
    import lsmetro_ros.nodes as pkg

    names = []
    for m in pkgutil.iter_modules(pkg.__path__):
        if m.name.startswith('_'):
            continue
        if hasattr(importlib.import_module(f'lsmetro_ros.nodes.{m.name}'), 'main'):
            names.append(m.name)
    return sorted(names)


def node_params(name: str) -> dict[str, C.Param]:
    """The parameter specs node ``name`` declares (``use_sim_time`` aside)."""
    module = importlib.import_module(f'lsmetro_ros.nodes.{name}')
    if hasattr(module, 'PARAMS'):
        return dict(module.PARAMS)
    for v in vars(module).values():
        if isinstance(v, type) and issubclass(v, C.SimInstrumentNode) \
                and v is not C.SimInstrumentNode:
            return v.param_specs()
    raise LookupError(f'lsmetro_ros.nodes.{name}: no PARAMS and no SimInstrumentNode')


def _type(default) -> str:
    t = default if isinstance(default, Parameter.Type) \
        else Parameter.Type.from_parameter_value(default)
    return {'BOOL': 'bool', 'INTEGER': 'int', 'DOUBLE': 'float', 'STRING': 'str',
            'STRING_ARRAY': 'str[]', 'INTEGER_ARRAY': 'int[]', 'DOUBLE_ARRAY': 'float[]',
            'BOOL_ARRAY': 'bool[]'}[t.name]


def _default(default) -> str:
    if isinstance(default, Parameter.Type):
        return '`[]`'
    if isinstance(default, bool):
        return f'`{str(default).lower()}`'
    if isinstance(default, str):
        return f"`'{default}'`" if default else "`''`"
    if isinstance(default, list):
        return '`[' + ', '.join(f"'{x}'" if isinstance(x, str) else str(x)
                                for x in default) + ']`'
    return f'`{default!r}`'


def _range(spec: C.Param) -> str:
    parts = [spec.range] if spec.range else []
    if spec.choices:
        parts.append(' \\| '.join(f"`'{c}'`" for c in spec.choices))
    if spec.check:
        parts.append(spec.check[1])
    return '; '.join(parts)


def table(name: str) -> str:
    """The Markdown table of node ``name``'s parameters."""
    rows = ['| parameter | type | default | range | read-only | description |',
            '| --- | --- | --- | --- | --- | --- |']
    for pname, spec in node_params(name).items():
        rows.append(f'| `{pname}` | {_type(spec.default)} | {_default(spec.default)} | '
                    f'{_range(spec)} | {"yes" if spec.read_only else "no"} | '
                    f'{spec.description.replace("|", chr(92) + "|")} |')
    return '\n'.join(rows) + '\n'


def refresh(text: str) -> tuple[str, list[str]]:
    """``text`` with every parameter block regenerated, and the nodes without a block."""
    seen = set()

    def sub(m):
        seen.add(m[2])
        return m[1] + '\n' + table(m[2]) + '\n' + m[4]

    out = _BLOCK.sub(sub, text)
    return out, [n for n in node_names() if n not in seen]


def _read(path) -> str:
    try:
        return Path(path).read_text()
    except OSError as e:
        raise FileFormatError(path, e.strerror or str(e)) from None


def check(path) -> list[str]:
    """What is out of date in the file at ``path`` (empty when it agrees with the code)."""
    text = _read(path)
    new, missing = refresh(text)
    problems = [f'{path}: no parameter table of node {n}' for n in missing]
    if new != text:
        old = {m[2]: m[3] for m in _BLOCK.finditer(text)}
        problems += [f'{path}: the parameter table of {m[2]} differs from the descriptors '
                     '(python -m lsmetro_ros.nodes._describe --write ' + str(path) + ')'
                     for m in _BLOCK.finditer(new) if old.get(m[2]) != m[3]]
    return problems


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='python -m lsmetro_ros.nodes._describe',
                                 description=__doc__.split('\n')[0])
    g = ap.add_mutually_exclusive_group()
    g.add_argument('--write', metavar='MD', help='regenerate the tables in this file')
    g.add_argument('--check', metavar='MD', help='exit 1 when its tables are out of date')
    a = ap.parse_args(argv)
    try:
        if a.check:
            problems = check(a.check)
            for p in problems:
                print(f'error: {p}', file=sys.stderr)
            return 1 if problems else 0
        if a.write:
            path = Path(a.write)
            new, missing = refresh(_read(path))
            path.write_text(new)
            for n in missing:
                print(f'warning: {path}: no block for node {n} '
                      f'(add <!-- parameters: {n} --><!-- end parameters -->)', file=sys.stderr)
            return 0
    except FileFormatError as e:
        print(f'error: {e}', file=sys.stderr)
        return 1
    for n in node_names():
        print(f'### `{n}`\n\n{table(n)}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
