"""lsmetro dds clean: removes the shared-memory segments of dead processes, never live ones."""
import json
import subprocess
import sys
import time

from lsmetro_ros.cli import main
from lsmetro_ros.io import dds_shm

HOLD = r'''
import fcntl, os, sys, time
fd = os.open(sys.argv[1], os.O_RDONLY)
fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
print('locked', flush=True)
time.sleep(60)
'''


def _segment(d, name, size=4096):
    (d / name).write_bytes(b'\0' * size)
    (d / f'{name}_el').write_bytes(b'')


def test_clean_removes_dead_segments_only(tmp_path, capsys):
    _segment(tmp_path, 'fastdds_00112233aabbccdd', 8192)     # owner dead
    _segment(tmp_path, 'fastdds_ffeeddccbbaa9988')           # owner alive (below)
    (tmp_path / 'fastdds_port7001').write_bytes(b'x')        # ports: not touched
    (tmp_path / 'fastdds_0011223344556677').write_bytes(b'x')   # no lock file: dead
    holder = subprocess.Popen([sys.executable, '-c', HOLD,
                               str(tmp_path / 'fastdds_ffeeddccbbaa9988_el')],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == 'locked'
        segs = {s.path.name: s for s in dds_shm.segments(tmp_path)}
        assert set(segs) == {'fastdds_00112233aabbccdd', 'fastdds_ffeeddccbbaa9988',
                             'fastdds_0011223344556677'}
        assert segs['fastdds_ffeeddccbbaa9988'].alive
        assert not segs['fastdds_00112233aabbccdd'].alive
        # a dry run removes nothing
        assert main(['dds', 'clean', '--dir', str(tmp_path), '--dry-run', '--json',
                     '--min-age', '0']) == 0
        rep = json.loads(capsys.readouterr().out)
        assert rep['dry_run'] and len(rep['dead']) == 2 and rep['alive'] == 1
        assert (tmp_path / 'fastdds_00112233aabbccdd').exists()
        assert main(['dds', 'clean', '--dir', str(tmp_path)]) == 0     # too young
        assert 'removed 0 dead' in capsys.readouterr().out
        assert main(['dds', 'clean', '--dir', str(tmp_path), '--min-age', '0']) == 0
        assert 'removed 2 dead segment(s)' in capsys.readouterr().out
        left = sorted(p.name for p in tmp_path.iterdir())
        assert left == ['fastdds_ffeeddccbbaa9988', 'fastdds_ffeeddccbbaa9988_el',
                        'fastdds_port7001']
    finally:
        holder.kill()
        holder.wait()
    time.sleep(0.05)
    # its owner gone, the last segment goes too
    gone = dds_shm.clean(tmp_path, min_age_s=0)
    assert [s.path.name for s in gone] == ['fastdds_ffeeddccbbaa9988']
    assert sorted(p.name for p in tmp_path.iterdir()) == ['fastdds_port7001']
