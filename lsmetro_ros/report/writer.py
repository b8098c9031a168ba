"""Report files: ``report.md``, ``report.html``, ``results.json`` and figures, written safely.

:func:`write_report` builds the report in a staging folder beside the target and moves its
files into place when it is complete (io/outputs.py): a crash leaves the old report, and a
folder the command did not make is refused (or, with ``force``, only the report's own
files in it are replaced).

A report is a title, the rows (:class:`lsmetro_ros.verify.common.Row`), sections of
markdown-ish text (paragraphs, ``|`` tables, ``- `` lists) and figures (PNG files already
written into the staging directory by the caller's ``figures(dir)`` callback).
"""
from __future__ import annotations

import html
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from lsmetro_ros.io.fileio import provenance as make_provenance


def fmt(x, digits: int = 4) -> str:
    """A number for a table: ``-`` for None, fixed digits otherwise."""
    if x is None:
        return '-'
    if isinstance(x, bool):
        return 'yes' if x else 'no'
    if isinstance(x, (int, float)):
        return f'{x:.{digits}f}'
    return str(x)


def rows_table(rows) -> str:
    """The headline rows as a markdown table."""
    out = ['| paper | metric | unit | paper | ours, paper\'s method | ours, lsmetro | CRLB / '
           'predicted | note |', '|---|---|---|---|---|---|---|---|']
    for r in rows:
        out.append(f'| {r.paper} | {r.metric} | {r.unit} | {fmt(r.paper_value)} | '
                   f'{fmt(r.paper_method)} | {fmt(r.lsmetro)} | {fmt(r.crlb)} | {r.note} |')
    return '\n'.join(out)


def _md_to_html(text: str) -> str:
    out: list[str] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        ln = lines[i]
        if ln.startswith('|'):
            tbl = []
            while i < len(lines) and lines[i].startswith('|'):
                tbl.append(lines[i])
                i += 1
            cells = [[c.strip() for c in t.strip().strip('|').split('|')] for t in tbl]
            body = [c for c in cells[1:] if not all(set(x) <= set('-:') for x in c)]
            out.append('<table><tr>' + ''.join(f'<th>{html.escape(c)}</th>' for c in cells[0])
                       + '</tr>' + ''.join('<tr>' + ''.join(f'<td>{html.escape(c)}</td>'
                                                             for c in r) + '</tr>'
                                           for r in body) + '</table>')
            continue
        if ln.startswith('- '):
            items = []
            while i < len(lines) and lines[i].startswith('- '):
                items.append(f'<li>{html.escape(lines[i][2:])}</li>')
                i += 1
            out.append('<ul>' + ''.join(items) + '</ul>')
            continue
        if ln.startswith('```'):
            block = []
            i += 1
            while i < len(lines) and not lines[i].startswith('```'):
                block.append(lines[i])
                i += 1
            i += 1
            out.append('<pre>' + html.escape('\n'.join(block)) + '</pre>')
            continue
        if ln.strip():
            out.append(f'<p>{html.escape(ln)}</p>')
        i += 1
    return '\n'.join(out)


_CSS = ('body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}'
        'table{border-collapse:collapse;margin:1em 0;font-size:90%}'
        'td,th{border:1px solid #bbb;padding:3px 6px;text-align:right}'
        'th{background:#eee}td:nth-child(2),td:last-child{text-align:left}'
        'img{max-width:100%;border:1px solid #ddd}figcaption{font-size:90%;color:#555}'
        'pre{background:#f6f6f6;padding:6px}')


def write_report(out_dir, *, title: str, rows: Sequence, sections: Sequence[tuple[str, str]],
                 figures: Callable[[Path], list[tuple[str, str]]] | None = None,
                 extra: dict[str, Any] | None = None, method: str = 'lsmetro verify',
                 inputs: dict[str, Any] | None = None, command: str = 'lsmetro report',
                 force: bool = False) -> Path:
    """Write ``report.md``, ``report.html``, ``results.json`` and figures into ``out_dir``.

    rows : :class:`~lsmetro_ros.verify.common.Row` objects; sections : (heading, text);
    figures : called with the staging directory, writes PNGs there and returns
    ``[(file name, caption)]``; extra : more JSON beside ``rows`` in results.json.
    ``out_dir`` is written by io/outputs.staged_dir as ``command``: a folder that
    ``command`` did not make is refused unless ``force``, and then only the report's own
    files are replaced (see the module docstring).
    """
    from lsmetro_ros.io.outputs import staged_dir

    out = Path(out_dir)
    with staged_dir(out, command=command, force=force) as stage:
        figs = figures(stage) if figures is not None else []
        prov = make_provenance(method, inputs)
        results = {'rows': [r.as_json() for r in rows], 'provenance': prov}
        if extra:
            results.update(extra)
        (stage / 'results.json').write_text(json.dumps(results, indent=1, default=float) + '\n')
        md = [f'# {title}', '', '## Headline numbers', '', rows_table(rows), '']
        for head, text in sections:
            md += [f'## {head}', '', text.strip(), '']
        if figs:
            md += ['## Figures', '']
            for name, cap in figs:
                md += [f'![{cap}]({name})', '', f'*{cap}*', '']
        md += ['---', '', f'Generated by {prov["software"]} at {prov["time_utc"]}.', '']
        (stage / 'report.md').write_text('\n'.join(md))
        h = [f'<!doctype html><html><head><meta charset="utf-8"><title>{html.escape(title)}'
             f'</title><style>{_CSS}</style></head><body>', f'<h1>{html.escape(title)}</h1>',
             '<h2>Headline numbers</h2>', _md_to_html(rows_table(rows))]
        for head, text in sections:
            h += [f'<h2>{html.escape(head)}</h2>', _md_to_html(text)]
        if figs:
            h.append('<h2>Figures</h2>')
            for name, cap in figs:
                h.append(f'<figure><img src="{html.escape(name)}" alt="{html.escape(cap)}">'
                         f'<figcaption>{html.escape(cap)}</figcaption></figure>')
        h.append('</body></html>')
        (stage / 'report.html').write_text('\n'.join(h))
    return out
