"""The golden bags in bags/: readable by both readers, consistent with their truth files."""
import shutil
from pathlib import Path

import pytest

from lsmetro_ros.io import bag as B
from lsmetro_ros.io import messages as M
from lsmetro_ros.io.extrinsics import read_calibration, read_field
from lsmetro_ros.io.fileio import load_yaml

BAGS = Path(__file__).resolve().parents[1] / 'bags'
GOLDEN = sorted(p for p in BAGS.iterdir() if (p / 'metadata.yaml').exists()) \
    if BAGS.is_dir() else []


def test_every_builtin_scenario_has_a_golden_bag():
    from lsmetro_ros.sim.scenario import list_scenarios

    missing = sorted(set(list_scenarios()) - {p.name for p in GOLDEN})
    assert not missing, f'no golden bag for {missing}: run scripts/make_golden_bags.sh {missing}'


@pytest.mark.parametrize('bag_dir', GOLDEN, ids=[p.name for p in GOLDEN])
def test_golden_bag(bag_dir):
    size = sum(f.stat().st_size for f in bag_dir.iterdir())
    assert size < 2 * 1024 * 1024
    info = B.bag_info(bag_dir)
    assert info['storage'] == 'mcap' and info['duration_ns'] > 0
    assert info['topics']['/clock']['count'] >= 2
    assert info['topics']['/diagnostics']['count'] >= 1
    measurement = [t for t in info['topics'] if t not in ('/clock', '/diagnostics')]
    assert measurement, 'a golden bag without any measurement topic'
    for t in measurement:
        if t in M.TOPIC_TYPES:
            assert info['topics'][t]['type'] == M.TOPIC_TYPES[t], t
        else:
            assert t.startswith('/sim/truth/'), t
    truth = load_yaml(bag_dir / 'truth.yaml')
    assert truth['scenario'] == bag_dir.name and truth['seed'] == 0
    assert truth['provenance']['bag_mcap_sha256']   # which recording the truth belongs to
    if (bag_dir / 'calibration_true.yaml').exists():
        read_calibration(bag_dir / 'calibration_true.yaml')
    fld = read_field(bag_dir / 'field_true.yaml')
    assert fld.stations
    # the two readers agree byte for byte, and every message decodes to a payload
    a = sorted((t, ts, d) for t, _, ts, d in B.read_raw(bag_dir, topics=measurement))
    b = sorted(B.read_raw_mcap(bag_dir, topics=measurement))
    assert a == b
    seen: dict[str, int] = {}
    for _, topic, payload in B.read_payloads(bag_dir, topics=measurement):
        seen[topic] = seen.get(topic, 0) + 1
        assert isinstance(payload, dict), topic
    assert seen == {t: info['topics'][t]['count'] for t in measurement}
    # stamps of the stamped topics lie inside the plan of the truth file
    for t_ns, _topic, payload in B.read_payloads(bag_dir, topics=['/tracker/measurements']):
        assert 0 <= t_ns <= truth['duration_ns']
        assert payload['frame_id'].startswith('tracker_')


def test_bag_info_cli_and_truncated_bag(tmp_path, capsys):
    from lsmetro_ros.cli import main

    if not GOLDEN:
        pytest.skip('no golden bags')
    src = GOLDEN[0]
    assert main(['bag', 'info', str(src)]) == 0
    out = capsys.readouterr().out
    assert '/clock' in out and 'duration:' in out
    broken = tmp_path / 'broken'
    shutil.copytree(src, broken)
    mcap = next(broken.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) * 2 // 3])
    assert main(['bag', 'info', str(broken)]) == 1
    err = capsys.readouterr().err
    assert err.startswith('error:') and 'broken' in err
    (broken / 'metadata.yaml').unlink()
    assert main(['bag', 'info', str(broken)]) == 1
    assert 'metadata.yaml' in capsys.readouterr().err
    assert main(['bag', 'info', str(src), '--json']) == 0
    assert '"topics"' in capsys.readouterr().out
