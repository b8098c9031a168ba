"""Cut, unclosed and bit-flipped bags (issue 10, "Recording that survives a crash").

A cut or unclosed bag gives back every whole message before the damage with one warning
line; a flipped bit is an error naming the chunk (never a moved point); ``bag recover`` makes
a complete bag of what is left.
"""
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from lsmetro_ros.errors import FileFormatError
from lsmetro_ros.io import bag as B
from lsmetro_ros.io import messages as M

GOLDEN = Path(__file__).resolve().parents[2] / 'bags'
LINE = re.compile(r'recovered (\d+) messages up to t = ([0-9.]+) s; the file ends early at '
                  r'byte (\d+)')


def _pose(k: int):
    T = np.eye(4)
    T[:3, 3] = [k * 1e-3, 2.0, 3.0]
    return M.pose_to_msg(T, np.eye(6) * 1e-8, frame_id='tracker_1', stamp_ns=k * 10_000_000)


def _write(path, n=600, compression='none', chunk_size=4000):
    """n poses and n/10 clocks, small chunks; returns [(topic, t_ns, cdr)] as written."""
    ts = B.typestore()
    written = []
    with B.BagWriter(path, compression=compression, chunk_size=chunk_size) as w:
        w.add_topic('/tracker/ics_pose', M.POSE_COV)
        w.add_topic('/clock', M.CLOCK)
        for k in range(n):
            t = k * 10_000_000
            data = bytes(ts.serialize_cdr(_pose(k), M.POSE_COV))
            w.write_raw('/tracker/ics_pose', t, data)
            written.append(('/tracker/ics_pose', t, data))
            if k % 10 == 0:
                c = bytes(ts.serialize_cdr(M.payload_to_msg(M.CLOCK, t, stamp_ns=0), M.CLOCK))
                w.write_raw('/clock', t, c)
                written.append(('/clock', t, c))
    return written


def _chunks(bag_dir):
    """The chunk records of a bag's file (full scan): offset, length, message count."""
    return B.Bag(bag_dir, verify=True).contents[0].chunks


def _cut(src, dst, frac):
    shutil.copytree(src, dst)
    f = next(dst.glob('*.mcap'))
    data = f.read_bytes()
    f.write_bytes(data[:int(len(data) * frac)])
    return f, int(len(data) * frac)


@pytest.mark.parametrize('frac', [0.5, 0.99])
def test_cut_bag_gives_every_whole_message_and_one_line(tmp_path, frac, capsys):
    written = _write(tmp_path / 'bag')
    chunks = _chunks(tmp_path / 'bag')
    assert len(chunks) > 10
    _, cut = _cut(tmp_path / 'bag', tmp_path / 'cut', frac)
    whole = sum(c.messages for c in chunks if c.offset + c.length <= cut)
    got = [(t, ts, d) for t, _ty, ts, d in B.read_raw(tmp_path / 'cut')]
    assert len(got) == whole > 0
    assert set(got) <= set(written)                     # every byte as written
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('warning: '), err
    if frac == 0.5:
        m = LINE.search(err[0])
        assert m and int(m.group(1)) == whole, err
        assert int(m.group(3)) <= cut
        assert float(m.group(2)) == pytest.approx(max(ts for _, ts, _ in got) / 1e9, abs=1e-3)
    else:   # 99 %: the data section is whole, only the summary is cut
        assert f'recovered {len(written)} messages' in err[0] and 'summary' in err[0], err
    # one warning per file and process, however many readers open it
    list(B.read_payloads(tmp_path / 'cut'))
    assert capsys.readouterr().err == ''
    # bag info: exit 0, the line in its output
    from lsmetro_ros.cli import main

    assert main(['bag', 'info', str(tmp_path / 'cut')]) == 0
    out = capsys.readouterr()
    assert f'messages:  {whole}' in out.out and 'damaged:   ' in out.out and out.err == ''


def test_unclosed_recording_without_metadata_is_read(tmp_path, capsys):
    """What a killed recorder leaves: no metadata.yaml, no summary, the chunks flushed."""
    import time

    ts = B.typestore()
    w = B.BagWriter(tmp_path / 'rec', flush_period_s=1.0).open()
    w.add_topic('/tracker/ics_pose', M.POSE_COV)
    t0 = time.monotonic()
    for k in range(50):
        w.write_raw('/tracker/ics_pose', k, bytes(ts.serialize_cdr(_pose(k), M.POSE_COV)))
    w.flush_due(t0 + 0.45)                          # younger than flush_period_s / 2: kept
    assert w.chunks_written == 0
    w.flush_due(time.monotonic() + 0.5)             # old enough: written and fsynced
    assert w.chunks_written == 1
    w.write_raw('/tracker/ics_pose', 99, bytes(ts.serialize_cdr(_pose(99), M.POSE_COV)))
    # the process dies here: no close (the open chunk with message 99 is lost)
    assert not (tmp_path / 'rec' / 'metadata.yaml').exists()
    got = list(B.read_raw(tmp_path / 'rec'))
    assert [t for _, _, t, _ in got] == list(range(50))
    err = capsys.readouterr().err
    assert 'recovered 50 messages' in err and 'no metadata.yaml' in err
    info = B.bag_info(tmp_path / 'rec')
    assert info['message_count'] == 50 and info['recovery']


def _flip(src, dst, offset):
    shutil.copytree(src, dst)
    f = next(dst.glob('*.mcap'))
    data = bytearray(f.read_bytes())
    data[offset] ^= 0x04
    f.write_bytes(bytes(data))


@pytest.mark.parametrize('compression', ['none', 'zstd'])
def test_flipped_bit_in_a_chunk_is_an_error_naming_it(tmp_path, compression, capsys):
    from lsmetro_ros.cli import main

    _write(tmp_path / 'bag', compression=compression)
    chunks = _chunks(tmp_path / 'bag')
    k = len(chunks) // 2
    c = chunks[k]
    # a byte in the chunk's (compressed) records: past the record header and chunk header
    _flip(tmp_path / 'bag', tmp_path / 'flip', c.offset + c.length - 40)
    with pytest.raises(B.ChunkDamaged, match=f'chunk {k} at byte {c.offset}'):
        list(B.read_payloads(tmp_path / 'flip'))
    assert main(['bag', 'info', str(tmp_path / 'flip')]) == 1
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith('error: '), err
    assert f'chunk {k} at byte {c.offset}' in err[0]
    if compression == 'none':
        assert 'CRC mismatch' in err[0]


def test_flipped_pose_value_never_moves_a_point(tmp_path):
    """The observed failure: one byte of a coordinate changed, the command exited 0."""
    written = _write(tmp_path / 'bag', compression='none')
    data = next((tmp_path / 'bag').glob('*.mcap')).read_bytes()
    target = written[300][2]                           # a pose's CDR bytes
    at = data.index(target) + 40                       # inside the position doubles
    _flip(tmp_path / 'bag', tmp_path / 'flip', at)
    with pytest.raises(B.ChunkDamaged, match='CRC mismatch'):
        list(B.read_payloads(tmp_path / 'flip', ['/tracker/ics_pose']))


def test_flip_outside_the_chunks_is_caught_by_the_data_crc(tmp_path):
    written = _write(tmp_path / 'bag')
    c = _chunks(tmp_path / 'bag')[3]
    _flip(tmp_path / 'bag', tmp_path / 'flip', c.offset + c.length + 12)  # a message index
    # readers use the chunks' own (verified) records; bag info checks the data-section CRC
    assert len(list(B.read_raw(tmp_path / 'flip'))) == len(written)
    with pytest.raises(FileFormatError, match='data-section CRC mismatch'):
        B.bag_info(tmp_path / 'flip')
    res = B.recover_bag(tmp_path / 'flip', tmp_path / 'fixed')
    assert res['messages'] == len(written)
    assert B.bag_info(tmp_path / 'fixed')['recovery'] is None


def test_recover_round_trip(tmp_path, capsys):
    from lsmetro_ros.cli import main

    written = _write(tmp_path / 'bag', compression='zstd')
    (tmp_path / 'bag' / 'truth.yaml').write_text('format: x\n')
    _cut(tmp_path / 'bag', tmp_path / 'cut', 0.5)
    before = list(B.read_raw(tmp_path / 'cut'))
    capsys.readouterr()
    assert main(['bag', 'recover', str(tmp_path / 'cut'), '--out', str(tmp_path / 'fixed')]) \
        == 0
    out = capsys.readouterr().out
    assert f'{len(before)} messages' in out and 'ends early' in out
    fixed = tmp_path / 'fixed'
    info = B.bag_info(fixed)
    assert info['recovery'] is None and info['message_count'] == len(before) < len(written)
    assert info['crc']['chunks_with_crc'] == info['crc']['chunks'] > 0
    assert info['crc']['data_section'] == 'ok'
    assert list(B.read_raw(fixed)) == before
    meta = yaml.safe_load((fixed / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['message_count'] == len(before)
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    assert counts == {t: v['count'] for t, v in info['topics'].items()}
    assert 'lsmetro.recovery' in meta['custom_data']
    assert (fixed / 'truth.yaml').read_text() == 'format: x\n'
    # rosbag2's own reader library opens the result
    from rosbags.rosbag2 import Reader

    with Reader(fixed) as r:
        assert r.message_count == len(before)
    # refusals: inside the input bag, an existing output; nothing left behind
    assert main(['bag', 'recover', str(tmp_path / 'cut'), '--out',
                 str(tmp_path / 'cut' / 'fixed')]) == 1
    assert 'inside the input bag' in capsys.readouterr().err
    assert main(['bag', 'recover', str(tmp_path / 'cut'), '--out', str(fixed)]) == 1
    assert 'exists' in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bag', 'cut', 'fixed']


def test_golden_bag_without_crcs_says_so(capsys):
    from lsmetro_ros.cli import main

    src = GOLDEN / 'rlshs-field'
    if not (src / 'metadata.yaml').exists():
        pytest.skip('no golden bags')
    assert main(['bag', 'info', str(src)]) == 0
    out = capsys.readouterr().out
    assert re.search(r'crc: +0 of \d+ chunks carry a CRC', out), out
    assert 'cannot be detected' in out


def test_field_build_on_a_cut_recording(tmp_path, capsys):
    """A pipeline command on a cut bag: the recovery line, then its normal work (exit 0)."""
    from lsmetro_ros.cli import main

    src = GOLDEN / 'rlshs-field'
    if not (src / 'metadata.yaml').exists():
        pytest.skip('no golden bags')
    # the golden bag has one chunk (rosbags); re-chunk it small, then cut it
    bag = B.Bag(src)
    with B.BagWriter(tmp_path / 'rec', chunk_size=8000) as w:
        for t, v in bag.topics.items():
            w.add_topic(t, v['type'])
        for t, _ty, t_ns, data in bag.messages():
            w.write_raw(t, t_ns, data)
    for f in ('truth.yaml', 'certificates.yaml'):
        shutil.copy(src / f, tmp_path / 'rec' / f)
    _cut(tmp_path / 'rec', tmp_path / 'cut', 0.99)
    capsys.readouterr()
    code = main(['field', 'build', str(tmp_path / 'cut'), '--out', str(tmp_path / 'f.yaml'),
                 '--quiet'])
    err = capsys.readouterr().err
    assert code == 0, err
    assert err.count('recovered') == 1 and 'warning:' in err


def test_writer_left_by_an_exception_does_not_look_complete(tmp_path, capsys):
    ts = B.typestore()
    with pytest.raises(RuntimeError):
        with B.BagWriter(tmp_path / 'out') as w:
            w.add_topic('/tracker/ics_pose', M.POSE_COV)
            for k in range(14):
                w.write_raw('/tracker/ics_pose', k, bytes(ts.serialize_cdr(_pose(k),
                                                                           M.POSE_COV)))
            raise RuntimeError('the command failed')
    assert not (tmp_path / 'out' / 'metadata.yaml').exists()
    assert len(list(B.read_raw(tmp_path / 'out'))) == 14         # kept, and said so:
    assert 'recovered 14 messages' in capsys.readouterr().err
    assert B.bag_info(tmp_path / 'out')['recovery']
