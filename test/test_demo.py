"""The main job end to end (``lsmetro demo``), in a temporary directory."""
import json
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.integration, pytest.mark.timeout(1800)]


def test_demo_end_to_end_and_rerun_over_old_output(tmp_path):
    out = tmp_path / 'demo_out'
    cmd = [sys.executable, '-m', 'lsmetro_ros', 'demo', '--out', str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:] + r.stdout[-2000:]
    assert 'sphere spacing error: MPE' in r.stdout
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['passed'] is True
    assert summary['inspection']['globalized'] + summary['inspection']['dropped'] == \
        summary['inspection']['clouds_in'] > 0
    for f in ('field.yaml', 'calibration.yaml', 'report/report.md', 'report/report.html',
              'report/results.json', 'bags/inspection_global/metadata.yaml'):
        assert (out / f).is_file(), f
    rows = json.loads((out / 'report' / 'results.json').read_text())['rows']
    assert any('SSE' in row['metric'] for row in rows)
    # a second run replaces the old output (old bags rewritten, not refused); a file that
    # someone else put there stays (issue 10: only the files the demo writes are replaced)
    (out / 'report' / 'notes.txt').write_text('mine')
    old_md = (out / 'report' / 'report.md').read_text()
    r = subprocess.run(cmd + ['--seed', '1'], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    assert json.loads((out / 'summary.json').read_text())['seed'] == 1
    assert (out / 'report' / 'notes.txt').read_text() == 'mine'
    assert (out / 'report' / 'report.md').read_text() != old_md
    assert not [p for p in out.rglob('*') if '.partial-' in p.name or '.old-' in p.name]
