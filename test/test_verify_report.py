"""report/: the report's files are replaced together; md/html/json agree; figures render."""
import json

import numpy as np

from lsmetro_ros.report import figures as fg
from lsmetro_ros.report.writer import write_report
from lsmetro_ros.verify.common import Row, missing


def _write(out, value, figs=True):
    rows = [Row('RLSHS', 'Table 7 SSE MPE', 0.117, value, value / 2, None),
            missing('Chen', 'Ring gauge', None, 'no scenario')]

    def figures(d):
        fg.error_bars(d / 'e.png', {'a': [('D1', 1e-4, 2e-5), ('D2', -5e-5, None)]},
                      limit_m=2e-4)
        fg.layout(d / 'l.png', stations={'tracker_1': (np.eye(4), np.eye(6) * 1e-10)},
                  gcps={1: (np.ones(3), np.eye(3) * 1e-10)})
        return [('e.png', 'errors'), ('l.png', 'layout')]

    return write_report(out, title='t', rows=rows, sections=[('S', '| a | b |\n|---|---|\n'
                                                                   '| 1 | 2 |\n- item')],
                        figures=figures if figs else None)


def test_report_written_and_replaced_atomically(tmp_path):
    out = tmp_path / 'rep'
    _write(out, 0.1)
    (out / 'mine.txt').write_text('x')
    _write(out, 0.2, figs=False)
    # the old report's own figure goes, a file someone else put there stays (issue 10)
    assert (out / 'mine.txt').exists() and not (out / 'e.png').exists()
    res = json.loads((out / 'results.json').read_text())
    assert res['rows'][0]['paper_method'] == 0.2 and res['rows'][1]['lsmetro'] is None
    assert res['rows'][1]['note'] == 'not available: no scenario'
    assert '0.2000' in (out / 'report.md').read_text()
    assert '<table>' in (out / 'report.html').read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ['rep']


def test_failed_report_keeps_the_old_one(tmp_path):
    out = tmp_path / 'rep'
    _write(out, 0.1)

    def broken(d):
        raise RuntimeError('figure failed')

    try:
        write_report(out, title='t', rows=[], sections=[], figures=broken)
    except RuntimeError:
        pass
    assert json.loads((out / 'results.json').read_text())['rows'][0]['paper_method'] == 0.1
    assert sorted(p.name for p in tmp_path.iterdir()) == ['rep']
