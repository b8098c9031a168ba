"""The error catalogue (issue 10): every ``lsmetro`` subcommand, given bad input (a missing
file, a garbage file, a wrong type, an unknown key, a bad argument), exits 1 with exactly one
``error:`` line on stderr, the last one, and no traceback.

The commands run in process (``lsmetro_ros.cli.main``), so that the whole catalogue takes
seconds; one case goes through a real subprocess to check the entry point itself.
"""
import argparse
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from lsmetro_ros.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[2]
BAGS = ROOT / 'bags'
INSP = BAGS / 'rlshs-inspection'      # a golden bag with scanner clouds
FIELD = BAGS / 'rlshs-field'          # a golden bag with GCP measurements
CONFIG = ROOT / 'config'
#: commands that read no input file (their bad input is a bad option or value)
NO_INPUT_FILES = {'bench', 'dds', 'demo', 'security'}


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    """The bad inputs, written once."""
    d = tmp_path_factory.mktemp('bad')
    f = {'dir': d, 'missing': d / 'missing.yaml', 'missing_bag': d / 'no_bag'}

    def put(name, data):
        p = d / name
        p.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
        f[name.split('.')[0]] = p

    put('garbage.yaml', 'a: [unclosed\n  b: }\n')
    (d / 'binary.yaml').write_bytes(bytes(range(256)) * 4)
    f['binary'] = d / 'binary.yaml'
    notbag = d / 'notbag'
    notbag.mkdir()
    (notbag / 'metadata.yaml').write_text('just text\n')
    (notbag / 'notbag_0.mcap').write_bytes(b'\x89MCAP0\r\n' + b'\x00' * 64)
    f['notbag'] = notbag
    base = str(CONFIG / 'scenarios' / 'rlshs-field.yaml')
    put('scn_unknown.yaml', {'format': 'lsmetro-scenario', 'version': 1, 'extends': base,
                             'noise_scale': 3.0})
    put('scn_type.yaml', {'format': 'lsmetro-scenario', 'version': 1, 'extends': base,
                          'plan': {'timing': {'dwell_s': 'long'}}})
    cal = yaml.safe_load((INSP / 'calibration_true.yaml').read_text())
    put('cal_frames.yaml', {**cal, 'parent_frame': 'flange', 'child_frame': 'camera'})
    put('cal_unknown.yaml', {**cal, 'scale': 1.0})
    fld = yaml.safe_load((INSP / 'field_true.yaml').read_text())
    put('field_type.yaml', {**fld, 'variance_factor': 'abc'})
    put('field_unknown.yaml', {**fld, 'stations': {**fld['stations'], 'tracker_9': {
        **fld['stations']['tracker_1'], 'weight': 1}}})
    ver = yaml.safe_load((CONFIG / 'verify' / 'rlshs.yaml').read_text())
    put('verify_unknown.yaml', {**ver, 'sse': {**ver['sse'], 'mpe_limit': 0.2}})
    put('verify_type.yaml', {**ver, 'transfer': {**ver['transfer'], 'mpe_limit_mm': 'abc'}})
    graph = yaml.safe_load((CONFIG / 'graphs' / 'cell.yaml').read_text())
    put('graph_unknown.yaml', {**graph, 'node': graph['nodes']})
    put('graph_type.yaml', {**graph, 'nodes': [{**graph['nodes'][0], 'required': 'yes'}]})
    cert = yaml.safe_load((FIELD / 'certificates.yaml').read_text())
    put('cert_unknown.yaml', {**cert, 'bogus': 1})
    put('cert_type.yaml', {**cert, 'rig': {**cert['rig'], 'distance_sigma_m': 'tiny'}})
    return f


def _cases(f):
    """(argv, what) for every subcommand: at least one bad input each."""
    o = f['dir']
    cal, fld = str(INSP / 'calibration_true.yaml'), str(INSP / 'field_true.yaml')
    cases = [
        (['bag', 'info', f['missing_bag']], 'missing bag'),
        (['bag', 'info', f['garbage']], 'garbage file'),
        (['bag', 'info', f['notbag']], 'not a bag'),
        (['bag', 'info'], 'usage'),
        (['bag', 'recover', f['missing_bag'], '--out', o / 'fixed'], 'missing bag'),
        (['bag', 'recover', f['notbag'], '--out', o / 'fixed'], 'not a bag'),
        (['bag', 'recover', f['garbage'], '--out', o / 'fixed'], 'garbage file'),
        (['field', 'build', f['missing_bag'], '--out', o / 'f.yaml'], 'missing bag'),
        (['field', 'build', f['notbag'], '--out', o / 'f.yaml'], 'not a bag'),
        (['field', 'build', FIELD, '--out', o / 'f.yaml', '--bars', f['cert_unknown'],
          '--quiet'], 'unknown key'),
        (['field', 'build', FIELD, '--out', o / 'f.yaml', '--bars', f['garbage'], '--quiet'],
         'garbage file'),
        (['field', 'build', FIELD, '--out', o / 'f.yaml', '--bars', f['cert_type'],
          '--quiet'], 'wrong type'),
        (['field', 'align-igps', f['missing_bag'], '--out', o / 'f.yaml'], 'missing bag'),
        (['field', 'align-igps', f['notbag'], '--out', o / 'f.yaml'], 'not a bag'),
        (['field', 'study', '--scenario', f['scn_unknown'], '--seeds', '1'], 'unknown key'),
        (['field', 'study', '--seeds', 'many'], 'usage'),
        (['calibrate', 'study', '--scenario', f['scn_type'], '--seeds', '1'], 'wrong type'),
        (['calibrate', 'study', '--scenario', f['missing']], 'missing file'),
        (['globalize', f['missing_bag'], '--calib', cal, '--field', fld, '--out', o / 'g'],
         'missing bag'),
        (['globalize', INSP, '--calib', f['cal_frames'], '--field', fld, '--out', o / 'g'],
         'wrong frames'),
        (['globalize', INSP, '--calib', f['cal_unknown'], '--field', fld, '--out', o / 'g'],
         'unknown key'),
        (['globalize', INSP, '--calib', cal, '--field', f['field_type'], '--out', o / 'g'],
         'wrong type'),
        (['globalize', INSP, '--calib', cal, '--field', f['field_unknown'], '--out', o / 'g'],
         'unknown key'),
        (['globalize', INSP, '--calib', f['binary'], '--field', fld, '--out', o / 'g'],
         'binary file'),
        (['globalize', INSP, '--calib', f['missing'], '--field', fld, '--out', o / 'g'],
         'missing file'),
        (['simulate', f['missing'], '--out', o / 's'], 'missing file'),
        (['simulate', f['garbage'], '--out', o / 's'], 'garbage file'),
        (['simulate', f['scn_unknown'], '--out', o / 's'], 'unknown key'),
        (['simulate', f['scn_type'], '--out', o / 's'], 'wrong type'),
        (['simulate', 'rlshs-field', '--out', o / 's', '--rate', 'fast'], 'usage'),
        (['launch', f['missing'], '--dry-run'], 'missing file'),
        (['launch', f['garbage'], '--dry-run'], 'garbage file'),
        (['launch', f['graph_unknown'], '--dry-run'], 'unknown key'),
        (['launch', f['graph_type'], '--dry-run'], 'wrong type'),
        (['reproduce', 'rlshs', '--out', o / 'r', '--config', f['verify_unknown']],
         'unknown key'),
        (['reproduce', 'rlshs', '--out', o / 'r', '--config', f['missing']], 'missing file'),
        (['reproduce', 'nopaper', '--out', o / 'r'], 'usage'),
        (['run', 'no_such_node'], 'unknown node'),
        (['demo', '--seed', 'abc'], 'usage'),
        (['dds', 'clean', '--min-age', 'old'], 'usage'),
    ]
    for method in ('lsmetro', 'rlshs-mnct', 'conventional', 'igps-tracker', 'igps-no-tracker'):
        cases += [
            (['calibrate', method, f['missing_bag'], '--out', o / 'c.yaml'], 'missing bag'),
            (['calibrate', method, f['notbag'], '--out', o / 'c.yaml', '--certificates',
              f['cert_unknown']], 'unknown key'),
        ]
    cases += [(['calibrate', 'lsmetro', f['notbag'], '--out', o / 'c.yaml', '--certificates',
                f['garbage']], 'garbage file'),
              (['calibrate', 'lsmetro', f['notbag'], '--out', o / 'c.yaml', '--certificates',
                f['cert_type']], 'wrong type')]
    for test in ('sse', 'transfer', 'lengths', 'igps'):
        cases += [(['verify', test, '--config', f['verify_unknown']], 'unknown key'),
                  (['verify', test, '--config', f['missing']], 'missing file'),
                  (['verify', test, '--seed', 'x'], 'usage')]
    cases.append((['verify', 'transfer', '--config', f['verify_type']], 'wrong type'))
    # a bad option for every subcommand (the commands without input files have only these)
    cases += [([*leaf, '--no-such-option'], 'usage') for leaf in _leaves(build_parser())]
    return [([str(a) for a in argv], what) for argv, what in cases]


def _leaves(parser, prefix=()):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield prefix
        return
    for name, sp in subs[0].choices.items():
        yield from _leaves(sp, (*prefix, name))


def _check(rc, err, argv, what):
    lines = [x for x in err.splitlines() if x.strip()]
    errors = [x for x in lines if x.startswith('error:')]
    where = f'{" ".join(argv)} ({what}): rc={rc}, stderr={err[-1500:]!r}'
    assert rc == 1, where
    assert 'Traceback' not in err, where
    assert len(errors) == 1 and lines[-1] == errors[0], where


class _Names(dict):
    """Placeholders ``{name}`` for the files of the fixture (filled in when a case runs)."""

    def __missing__(self, key):
        return Path('{' + key + '}')


CASES = _cases(_Names())


def test_every_subcommand_has_bad_input_cases():
    covered = {tuple(a for a in argv[:2] if not a.startswith('-') and '{' not in a)
               for argv, what in CASES if what != 'usage'}
    leaves = set(_leaves(build_parser()))
    missing = [leaf for leaf in leaves if leaf[0] not in NO_INPUT_FILES and
               not any(c[:len(leaf)] == leaf for c in covered)]
    assert not missing, f'subcommands without a bad-input-file case: {missing}'
    assert {c[:len(leaf)] for c in covered for leaf in leaves} and len(CASES) > 2 * len(leaves)


@pytest.mark.parametrize('argv,what', CASES,
                         ids=[f'{" ".join(a[:2])}-{w}-{i}' for i, (a, w) in enumerate(CASES)])
def test_one_error_line(argv, what, files, capsys):
    names = {k: str(v) for k, v in files.items()}
    argv = [a.format(**names) for a in argv]
    t0 = time.perf_counter()
    rc = main(argv)
    dt = time.perf_counter() - t0
    _check(rc, capsys.readouterr().err, argv, what)
    assert dt < 30, f'{argv}: {dt:.1f} s to refuse a bad input'


def test_the_error_names_file_and_key(files, capsys):
    assert main(['globalize', str(INSP), '--calib', str(INSP / 'calibration_true.yaml'),
                 '--field', str(files['field_type']), '--out', str(files['dir'] / 'g')]) == 1
    assert capsys.readouterr().err.strip() == (
        f"error: {files['field_type']}: key 'variance_factor': expected a number >= 0 or "
        "null, got 'abc'")
    assert main(['launch', str(files['graph_unknown']), '--dry-run']) == 1
    assert "graph_unknown.yaml: key 'node': unknown key" in capsys.readouterr().err


def _bag_info_runs(monkeypatch, func) -> None:
    """Make ``lsmetro bag info`` call ``func`` (to raise what a command could raise)."""
    import lsmetro_ros.cli as cli
    orig = cli.build_parser

    def build():
        parser = orig()
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        bag = sub.choices['bag']
        bsub = next(a for a in bag._actions if isinstance(a, argparse._SubParsersAction))
        bsub.choices['info'].set_defaults(func=func)
        return parser
    monkeypatch.setattr(cli, 'build_parser', build)


def test_expected_os_and_yaml_errors_become_one_line(monkeypatch, capsys):
    import lsmetro_ros.cli as cli

    for exc, text in ((PermissionError(13, 'Permission denied', '/x/calib.yaml'),
                       'error: /x/calib.yaml: Permission denied'),
                      (IsADirectoryError(21, 'Is a directory', '/x'),
                       'error: /x: Is a directory'),
                      (OSError(28, 'No space left on device'),
                       'error: No space left on device'),
                      (yaml.YAMLError('bad\nthing'), 'error: not valid YAML: bad; thing')):
        def func(args, exc=exc):
            raise exc
        _bag_info_runs(monkeypatch, func)
        rc = cli.main(['bag', 'info', 'x'])
        err = capsys.readouterr().err
        _check(rc, err, ['bag', 'info'], type(exc).__name__)
        assert err.strip() == text


def test_a_bug_keeps_its_traceback_with_a_note(monkeypatch, capsys):
    import lsmetro_ros.cli as cli

    def bug(args):
        return {}['no such key']
    _bag_info_runs(monkeypatch, bug)
    rc = cli.main(['bag', 'info', 'x'])
    err = capsys.readouterr().err
    assert rc == 1 and 'Traceback' in err and "KeyError: 'no such key'" in err
    assert err.strip().splitlines()[-1].startswith('error: internal error (KeyError), a bug')


def test_the_entry_point_as_a_subprocess(files):
    r = subprocess.run([sys.executable, '-m', 'lsmetro_ros', 'launch', str(files['garbage']),
                        '--dry-run'], capture_output=True, text=True, timeout=60,
                       cwd=ROOT)
    assert r.returncode == 1
    assert r.stderr.strip().startswith(f'error: {files["garbage"]}: not valid YAML at line 2')
    assert len(r.stderr.strip().splitlines()) == 1
