"""Outputs never destroy anything (issue 10): each case observed on main, now refused or safe.

Observed: ``reproduce``/``verify --out DIR`` deleted what was in DIR (``--out .`` would wipe
the working folder); ``field build BAG --out BAG/x.mcap`` overwrote the raw recording; a
failed command left a partial bag that ``bag info`` accepted.
"""
import hashlib
import json
import os
import shutil
from pathlib import Path

import pytest

from lsmetro_ros.cli import main
from lsmetro_ros.io import outputs as O

BAGS = Path(__file__).resolve().parents[2] / 'bags'


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _bag_copy(tmp_path, name) -> Path:
    dst = tmp_path / name
    shutil.copytree(BAGS / name, dst)
    return dst


def _no_partials(folder: Path) -> None:
    left = [p.name for p in folder.iterdir() if '.partial-' in p.name or '.old-' in p.name]
    assert not left, left


# ---------------------------------------------------------------- folders not ours

def test_reproduce_refuses_a_foreign_folder(tmp_path, capsys):
    (tmp_path / 'thesis.tex').write_text('years of work')
    assert main(['reproduce', 'rlshs', '--out', str(tmp_path), '--seeds', '1', '--quick',
                 '--quiet']) == 1
    err = capsys.readouterr().err
    assert err.startswith('error: --out ') and str(tmp_path) in err and '--force' in err
    assert (tmp_path / 'thesis.tex').read_text() == 'years of work'


def test_reproduce_out_dot_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'notes.txt').write_text('x')
    assert main(['reproduce', 'chen', '--out', '.', '--seeds', '1', '--quick']) == 1
    assert 'error: --out .' in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ['notes.txt']


def test_demo_refuses_a_foreign_folder(tmp_path, capsys):
    (tmp_path / 'data.csv').write_text('1,2\n')
    assert main(['demo', '--out', str(tmp_path)]) == 1
    assert 'error: --out' in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ['data.csv']


def test_report_force_replaces_only_its_files_and_reuses_its_own(tmp_path):
    """--force into a foreign folder: the report's files are written, the rest stays; the
    same command may then write there again without --force, and its stale files go."""
    from lsmetro_ros.report.writer import write_report
    from lsmetro_ros.verify.common import Row

    rows = [Row('p', 'm', 1.0, 1.1, 1.05, 1.0)]
    (tmp_path / 'mine.txt').write_text('keep me')
    (tmp_path / 'results.json').write_text('{"old": true}')

    def fig(name):
        def figures(d):
            (d / name).write_bytes(b'\x89PNG')
            return [(name, 'a figure')]
        return figures

    with pytest.raises(O.OutputError, match='--force'):
        write_report(tmp_path, title='t', rows=rows, sections=[], command='lsmetro reproduce')
    assert json.loads((tmp_path / 'results.json').read_text()) == {'old': True}
    write_report(tmp_path, title='t', rows=rows, sections=[], figures=fig('a.png'),
                 command='lsmetro reproduce', force=True)
    assert (tmp_path / 'mine.txt').read_text() == 'keep me'
    assert json.loads((tmp_path / 'results.json').read_text())['rows'][0]['paper'] == 'p'
    assert (tmp_path / 'a.png').exists()
    # again, without --force: a folder this command made; a.png is not written this time
    write_report(tmp_path, title='t', rows=rows, sections=[], figures=fig('b.png'),
                 command='lsmetro reproduce')
    assert (tmp_path / 'b.png').exists() and not (tmp_path / 'a.png').exists()
    assert (tmp_path / 'mine.txt').read_text() == 'keep me'
    # another command does not reuse it
    with pytest.raises(O.OutputError, match='made by `lsmetro reproduce`'):
        write_report(tmp_path, title='t', rows=rows, sections=[], command='lsmetro demo')
    _no_partials(tmp_path)


def test_claim_dir_reuse_and_refusal(tmp_path):
    out = tmp_path / 'demo'
    O.claim_dir(out, command='lsmetro demo', entries=['summary.json', 'bags'])
    (out / 'summary.json').write_text('{}')
    (out / 'bags').mkdir()
    # a re-run: the old summary goes at the start (written again only when done)
    O.claim_dir(out, command='lsmetro demo', entries=['summary.json', 'bags'])
    assert not (out / 'summary.json').exists() and (out / 'bags').is_dir()
    with pytest.raises(O.OutputError):
        O.claim_dir(out, command='lsmetro simulate', entries=[])
    # a file where a folder is wanted
    (tmp_path / 'f').write_text('x')
    with pytest.raises(O.OutputError, match='file'):
        O.claim_dir(tmp_path / 'f', command='lsmetro demo', entries=[])


# ---------------------------------------------------------------- outputs inside inputs

def test_field_build_never_writes_into_its_bag(tmp_path, capsys):
    bag = _bag_copy(tmp_path, 'rlshs-field')
    mcap = bag / 'rlshs-field.mcap'
    before = {p.name: _sha(p) for p in bag.iterdir()}
    for argv in (['--out', str(mcap)], ['--out', str(bag / 'field.yaml')],
                 ['--out', str(tmp_path / 'f.yaml'), '--report', str(bag / 'r.json')],
                 ['--out', str(bag)]):
        assert main(['field', 'build', str(bag), *argv, '--quiet']) == 1
        err = capsys.readouterr().err
        assert err.startswith('error: --out') and 'input' in err, err
    assert {p.name: _sha(p) for p in bag.iterdir()} == before
    assert not (tmp_path / 'f.yaml').exists()


def test_calibrate_and_align_never_write_into_their_bag(tmp_path, capsys):
    bag = _bag_copy(tmp_path, 'rlshs-mnct')
    before = {p.name: _sha(p) for p in bag.iterdir()}
    assert main(['calibrate', 'lsmetro', str(bag), '--out', str(bag / 'metadata.yaml'),
                 '--quiet']) == 1
    assert 'input folder' in capsys.readouterr().err
    assert main(['field', 'align-igps', str(bag), '--out', str(bag / 'x' / 'f.yaml'),
                 '--quiet']) == 1
    assert 'input folder' in capsys.readouterr().err
    assert {p.name: _sha(p) for p in bag.iterdir()} == before


def test_globalize_and_verify_never_write_into_their_inputs(tmp_path, capsys):
    bag = _bag_copy(tmp_path, 'rlshs-inspection')
    before = {p.name: _sha(p) for p in bag.iterdir()}
    calib, fld = bag / 'calibration_true.yaml', bag / 'field_true.yaml'
    assert main(['globalize', str(bag), '--calib', str(calib), '--field', str(fld),
                 '--out', str(bag / 'global')]) == 1
    assert 'input folder' in capsys.readouterr().err
    assert main(['globalize', str(bag), '--calib', str(calib), '--field', str(fld),
                 '--out', str(bag)]) == 1
    assert 'is the input' in capsys.readouterr().err
    assert main(['verify', 'sse', '--bag', str(bag), '--json', str(bag / 'r.json')]) == 1
    assert 'error: --json' in capsys.readouterr().err
    assert {p.name: _sha(p) for p in bag.iterdir()} == before


def test_globalize_refuses_a_foreign_folder(tmp_path, capsys):
    bag = BAGS / 'rlshs-inspection'
    out = tmp_path / 'g'
    out.mkdir()
    (out / 'keep.txt').write_text('x')
    assert main(['globalize', str(bag), '--calib', str(bag / 'calibration_true.yaml'),
                 '--field', str(bag / 'field_true.yaml'), '--out', str(out)]) == 1
    assert '--force' in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ['keep.txt']


# ---------------------------------------------------------------- failures half-way

def _cut_read_raw(monkeypatch, after: int):
    """io.bag.read_raw that fails after ``after`` messages (a bag damaged half-way)."""
    import lsmetro_ros.io.bag as bagmod
    from lsmetro_ros.errors import FileFormatError

    real = bagmod.read_raw

    def cut(bag, *a, **kw):
        for k, item in enumerate(real(bag, *a, **kw)):
            if k == after:
                raise FileFormatError(bag, 'the file ends early (injected)')
            yield item
    monkeypatch.setattr(bagmod, 'read_raw', cut)


def test_globalize_failing_half_way_leaves_no_bag(tmp_path, monkeypatch, capsys):
    bag = BAGS / 'rlshs-inspection'
    out = tmp_path / 'glob'
    _cut_read_raw(monkeypatch, after=40)
    assert main(['globalize', str(bag), '--calib', str(bag / 'calibration_true.yaml'),
                 '--field', str(bag / 'field_true.yaml'), '--out', str(out)]) == 1
    assert 'ends early (injected)' in capsys.readouterr().err
    assert not out.exists()
    _no_partials(tmp_path)
    # (the success path, staging renamed into place: test_player_replay's offline
    # globalize and test_demo read the bag at --out)


def test_simulate_failing_half_way_leaves_no_bag(tmp_path, monkeypatch, capsys):
    """The graph dies after 14 messages (observed: a partial bag `bag info` accepted)."""
    from lsmetro_ros.io.bag import BagWriter
    from lsmetro_ros.nodes import _simgraph
    from lsmetro_ros.pipeline.simulate import SimulationError

    def dies(cell, out, **kw):
        with BagWriter(out) as w:
            w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
            for k in range(14):
                w.write_raw('/clock', k, b'\x00\x01\x00\x00' + bytes(8))
        assert (out / 'metadata.yaml').exists()      # a valid-looking bag, staged
        raise SimulationError('no message for 1 s (injected)')

    monkeypatch.setattr(_simgraph, '_run_graph', dies)
    out = tmp_path / 'bag'
    with pytest.raises(SimulationError):
        _simgraph.simulate('rlshs-field', out, cell=object(), progress=False)
    assert not out.exists()
    _no_partials(tmp_path)

    def interrupted(cell, out, **kw):
        out.mkdir()
        (out / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
        raise KeyboardInterrupt

    monkeypatch.setattr(_simgraph, '_run_graph', interrupted)
    with pytest.raises(KeyboardInterrupt):
        _simgraph.simulate('rlshs-field', out, cell=object(), progress=True)
    assert 'nothing written to' in capsys.readouterr().err
    assert not out.exists()
    _no_partials(tmp_path)


def test_simulate_force_keeps_foreign_files(tmp_path, monkeypatch):
    from lsmetro_ros.nodes import _simgraph

    class Cell:
        def truth(self):
            return {'frames': {}}

    def ok(cell, out, **kw):
        assert out.name == 'bag'        # staged under the target's name (the MCAP's name)
        out.mkdir()
        (out / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
        (out / 'run.mcap').write_bytes(b'mcap')
        return {'bag': str(out), 'messages': 0}

    monkeypatch.setattr(_simgraph, '_run_graph', ok)
    out = tmp_path / 'bag'
    out.mkdir()
    (out / 'README').write_text('mine')
    with pytest.raises(O.OutputError, match='--force'):
        _simgraph.simulate('rlshs-field', out, cell=Cell(), progress=False)
    r = _simgraph.simulate('rlshs-field', out, cell=Cell(), progress=False, force=True)
    assert r['bag'] == str(out)
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(['README', 'metadata.yaml', 'run.mcap', 'truth.yaml', O.MANIFEST])
    # a bag is a recording: even the command's own bag is not replaced without --force
    with pytest.raises(O.OutputError, match='--force'):
        _simgraph.simulate('rlshs-field', out, cell=Cell(), progress=False)


def test_field_build_failing_at_the_report_leaves_no_field_file(tmp_path, monkeypatch,
                                                                capsys):
    """Field file and report are written together: a failure writing the second leaves
    neither (observed on main: the field file written, the report missing)."""
    import lsmetro_ros.io.fileio as fio
    from lsmetro_ros.errors import LsmetroError

    def broken(path, data):
        Path(path).write_text('{"partial": ')
        raise LsmetroError(f'{path}: disk full (injected)')

    monkeypatch.setattr(fio, 'write_json_atomic', broken)
    out, rep = tmp_path / 'field.yaml', tmp_path / 'field.json'
    assert main(['field', 'build', str(BAGS / 'rlshs-field'), '--out', str(out),
                 '--report', str(rep), '--quiet', '--bootstrap', '5']) == 1
    assert 'disk full (injected)' in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    monkeypatch.undo()
    assert main(['field', 'build', str(BAGS / 'rlshs-field'), '--out', str(out),
                 '--report', str(rep), '--quiet', '--bootstrap', '5']) == 0
    assert json.loads(rep.read_text())['field_file'] == str(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['field.json', 'field.yaml']


def test_leftovers_of_killed_runs_are_removed(tmp_path):
    """A SIGKILLed run leaves its hidden staging folder; the next run removes it (only
    when its process is gone)."""
    import subprocess
    import sys

    dead = subprocess.run([sys.executable, '-c', 'import os; print(os.getpid())'],
                          capture_output=True, text=True).stdout.strip()
    left = tmp_path / f'.bag.partial-{dead}'
    (left / 'bag').mkdir(parents=True)
    (left / 'bag' / 'metadata.yaml').write_text('x')
    alive = tmp_path / f'.bag.partial-{os.getppid()}'
    alive.mkdir()
    with O.staged_dir(tmp_path / 'bag', command='t') as stage:
        (stage / 'a').write_text('a')
    assert not left.exists() and alive.exists()
    assert (tmp_path / 'bag' / 'a').read_text() == 'a'


def test_staged_files_refuse_folders_and_clean_up(tmp_path):
    (tmp_path / 'd').mkdir()
    with pytest.raises(O.OutputError, match='folder'):
        with O.staged_files(tmp_path / 'd'):
            pass
    with pytest.raises(RuntimeError):
        with O.staged_files(tmp_path / 'a.yaml', None) as (a, b):
            assert b is None
            a.write_text('half')
            raise RuntimeError('boom')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['d']
