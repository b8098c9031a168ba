"""lsmetro verify: procedure and criterion printed, exit 1 when the test fails."""
import json

from lsmetro_ros.cli import main


def test_transfer_passes_and_fails_on_its_criterion(tmp_path, capsys):
    out = tmp_path / 't.json'
    assert main(['verify', 'transfer', '--seed', '1', '--method', 'lsmetro', '--quiet',
                 '--mpe', '0.5', '--json', str(out)]) == 0
    text = capsys.readouterr().out
    assert 'procedure:' in text and 'criterion:' in text and text.rstrip().endswith('PASS')
    res = json.loads(out.read_text())
    assert res['passed'] and 0 < res['results']['me_mm'] < res['results']['mpe_mm'] < 0.5
    assert main(['verify', 'transfer', '--seed', '1', '--method', 'best-fit', '--quiet',
                 '--mpe', '0.05']) == 1
    assert capsys.readouterr().out.rstrip().endswith('FAIL')


def test_sse_reports_every_distance_and_fails_a_tight_limit(capsys):
    rc = main(['verify', 'sse', '--seed', '3', '--grid-spacing', '8e-4', '--quiet',
               '--mpe', '0.001'])
    text = capsys.readouterr().out
    assert rc == 1 and text.rstrip().endswith('FAIL')
    assert text.count('tool_p') == 10 and 'chi2' in text and 'D2: MPE' in text


def test_bad_config_is_one_error_line(capsys):
    assert main(['verify', 'transfer', '--config', 'no-such-config', '--quiet']) == 1
    assert capsys.readouterr().err.startswith('error: ')
