"""Parameters mean what they say (issue 10): every parameter of every node has a descriptor
(a description; a range where numeric; read-only where the node reads it once), a change
the node cannot apply is refused, and invalid values are refused at start and at run time.

All nodes are built in this process (one rclpy context for the module), from the table
below: a parameter added without a descriptor, or live without being listed here, fails.
"""
import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.parameter import Parameter  # noqa: E402

from lsmetro_ros.errors import InputError  # noqa: E402
from lsmetro_ros.nodes import _common as C  # noqa: E402
from lsmetro_ros.nodes import _describe as D  # noqa: E402

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[2]
BAG = ROOT / 'bags' / 'chen-lengths'

#: the parameters each node applies while it runs; every other one is read-only
LIVE = {
    'agv_robot': set(), 'igps': set(), 'laser_tracker': set(), 'recorder': set(),
    'relay': set(),
    'scanner': {'decimate'},
    'sim_clock': {'rate'},
    'player': {'loop', 'exit_on_end'},
    'field_builder': {'expected_measurements', 'idle_timeout_s'},
    'feature_node': {'sphere_radius_m', 'detect_holes', 'hole_radius_max_m', 'scanner_sigma_m',
                     'marker_scale'},
    'globalizer': {'calibration_file', 'field_file', 'scanner_frame', 'world_frame',
                   'output_precision', 'uncertainty', 'scanner_sigma_m', 'max_pose_gap_s',
                   'exposure_s', 'stability_translation_m', 'stability_rotation_rad',
                   'stability_chi2', 'max_wait_s', 'max_pending', 'publish_scanner_pose',
                   'max_pose_lead_s', 'health_window_s', 'drop_warn_ratio', 'drop_error_ratio',
                   'clock_timeout_s'},
}


#: the parameters rclpy declares itself
ROS_OWN = {'use_sim_time', 'start_type_description_service'}


class _NoEvents:
    """A cell without events: the instrument nodes start without building a simulation."""

    def events(self, instrument=None):
        return []


@pytest.fixture(scope='module')
def ctx():
    from rclpy.context import Context

    c = Context()
    rclpy.init(context=c)
    yield c
    rclpy.try_shutdown(context=c)
    c.destroy()


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    from lsmetro_ros.core.se3 import make_transform
    from lsmetro_ros.io.extrinsics import (
        Calibration,
        Field,
        Station,
        write_calibration,
        write_field,
    )

    d = tmp_path_factory.mktemp('params')
    calib, field = d / 'calib.yaml', d / 'field.yaml'
    write_calibration(calib, Calibration(make_transform(np.eye(3), [0, 0, 0.1]),
                                         np.eye(6) * 1e-12, method='test'))
    write_field(field, Field({'tracker_1': Station('tracker_1', np.eye(4), np.eye(6) * 1e-12)},
                             method='test'))
    return d, calib, field


def _overrides(name, files, **extra):
    d, calib, field = files
    base = {'globalizer': {'calibration_file': str(calib), 'field_file': str(field),
                           'use_sim_time': False},
            'recorder': {'output': str(d / f'bag_{len(list(d.iterdir()))}'), 'topics': ['/none']},
            'player': {'bag': str(BAG), 'topics': ['/none'], 'start_delay': 0.0},
            'sim_clock': {'autostart': False, 'period': 0.1}}.get(name, {})
    return [Parameter(k, value=v) for k, v in {**base, **extra}.items()]


def _make(name, ctx, files, **extra):
    """Node ``name`` built in this process, with the parameter values ``extra``."""
    import importlib

    module = importlib.import_module(f'lsmetro_ros.nodes.{name}')
    cls = next(v for v in vars(module).values() if isinstance(v, type)
               and issubclass(v, rclpy.node.Node) and v.__module__ == module.__name__)
    kw = {'cell': _NoEvents()} if issubclass(cls, C.SimInstrumentNode) else {}
    return cls(context=ctx, parameter_overrides=_overrides(name, files, **extra), **kw)


@pytest.fixture(scope='module')
def nodes(ctx, files):
    built = {}
    try:
        for name in sorted(LIVE):
            built[name] = _make(name, ctx, files)
        yield built
    finally:
        for node in built.values():
            if callable(getattr(node, 'close', None)):
                node.close()
            node.destroy_node()


def _set(node, name, value):
    return node.set_parameters([Parameter(name, value=value)])[0]


def _current(node, name):
    from rclpy.exceptions import ParameterUninitializedException

    try:
        return node.get_parameter(name).value
    except ParameterUninitializedException:      # a typed array not set: try one
        return ['/x']


def test_the_table_names_every_node():
    assert set(LIVE) == set(D.node_names())
    assert len(LIVE) == 11


@pytest.mark.parametrize('name', sorted(LIVE))
def test_every_parameter_has_the_descriptor_intended(nodes, name):
    from rcl_interfaces.msg import ParameterType

    node = nodes[name]
    declared = set(node._parameters) - ROS_OWN
    assert declared == set(D.node_params(name)), 'declared outside the node\'s specs'
    assert LIVE[name] <= declared
    numeric = (ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_DOUBLE)
    for pname in sorted(declared):
        d = node.describe_parameter(pname)
        assert len(d.description) > 10, f'{name} {pname}: no description'
        assert d.read_only == (pname not in LIVE[name]), f'{name} {pname}: read_only'
        if d.type in numeric:
            assert d.integer_range or d.floating_point_range, f'{name} {pname}: no range'
        spec = D.node_params(name)[pname]
        if spec.choices:
            assert all(repr(c) in d.additional_constraints for c in spec.choices)
        if not isinstance(spec.default, Parameter.Type):      # typed, without a default
            assert spec.problem(spec.default) is None, f'{name} {pname}: invalid default'


@pytest.mark.parametrize('name', sorted(LIVE))
def test_read_only_parameters_refuse_a_change(nodes, name):
    node = nodes[name]
    for pname in sorted(set(D.node_params(name)) - LIVE[name]):
        r = _set(node, pname, _current(node, pname))
        assert not r.successful and 'read-only' in r.reason, (name, pname)


@pytest.mark.parametrize('name, param, value', [
    ('sim_clock', 'rate', 0.0), ('sim_clock', 'rate', -1.0), ('sim_clock', 'rate', 'fast'),
    ('sim_clock', 'period', 0.02),
    ('scanner', 'seed', 3), ('scanner', 'max_points', 100), ('scanner', 'decimate', 0),
    ('globalizer', 'output_topic', '/elsewhere'), ('globalizer', 'depth', 20),
    ('globalizer', 'compute_threads', 1), ('globalizer', 'max_pose_gap_s', -1.0),
    ('globalizer', 'max_pose_gap_s', 0.0), ('globalizer', 'diagnostics_period_s', 0.0),
    ('globalizer', 'output_precision', 'float16'), ('globalizer', 'max_pending', 0),
    ('globalizer', 'calibration_file', '/no/such/calib.yaml'),
    ('player', 'rate', 2.0), ('recorder', 'timestamp', 'receive'),
])
def test_observed_changes_are_refused(nodes, name, param, value):
    node = nodes[name]
    before = node.get_parameter(param).value
    r = _set(node, param, value)
    assert not r.successful and r.reason
    assert node.get_parameter(param).value == before


def test_a_refused_change_leaves_the_globalizer_as_it_was(nodes):
    g = nodes['globalizer']
    cfg = g.core.cfg
    r = g.set_parameters_atomically([Parameter('max_pose_gap_s', value=0.5),
                                     Parameter('max_pending', value=0)])
    assert not r.successful
    assert g.core.cfg is cfg and g.p['max_pose_gap_s'] == 3.0


def test_live_changes_take_effect(nodes):
    g = nodes['globalizer']
    assert _set(g, 'max_pose_gap_s', 0.5).successful
    assert g.core.poses.max_gap_ns == 500_000_000 and g.p['max_pose_gap_s'] == 0.5
    assert _set(g, 'output_precision', 'float32').successful
    assert g.core.cfg.precision == 'f4'
    assert _set(g, 'max_pose_lead_s', 5.0).successful
    assert g.core.cfg.max_pose_lead_ns == 5_000_000_000
    assert _set(g, 'drop_warn_ratio', 0.5).successful and g.p['drop_warn_ratio'] == 0.5
    s = nodes['scanner']
    assert _set(s, 'decimate', 3).successful
    cloud = np.zeros(10, dtype=[('x', 'f4'), ('y', 'f4'), ('z', 'f4')])
    out = s.transform('/scanner/points', {'frame_id': 'scanner', 'cloud': cloud})
    assert out['cloud'].size == 4
    p = nodes['player']
    assert _set(p, 'exit_on_end', False).successful and p.p['exit_on_end'] is False
    f = nodes['field_builder']
    assert _set(f, 'idle_timeout_s', 5.0).successful and f.p['idle_timeout_s'] == 5.0
    assert not _set(f, 'idle_timeout_s', 0.0).successful


def test_sim_clock_rate_change_applies_at_once(nodes, monkeypatch):
    from lsmetro_ros.nodes import sim_clock

    wall = [1000.0]
    monkeypatch.setattr(sim_clock.time, 'monotonic', lambda: wall[0])
    clk = nodes['sim_clock']          # 10x, ticks of 0.1 s, not started
    clk.start()
    wall[0] += 1.0
    clk._on_timer()
    assert clk.next_tick == 101        # ticks 0 .. 10 s
    assert _set(clk, 'rate', 20.0).successful and clk.rate == 20.0
    wall[0] += 1.0
    clk._on_timer()
    assert clk.next_tick == 301        # 10 s + 1 s at 20x: up to 30 s, no jump back or ahead
    assert 'running at 20x' in clk.diag.message


@pytest.mark.parametrize('name, param, value, match', [
    ('globalizer', 'max_pose_gap_s', -1.0, 'parameter max_pose_gap_s: expected a float in '
                                           '(0, 3600], got -1.0'),
    ('globalizer', 'diagnostics_period_s', 0.0, 'parameter diagnostics_period_s'),
    ('globalizer', 'uncertainty', 'all', "one of 'none', 'sigma', 'covariance'"),
    ('globalizer', 'reload_check_period_s', 0.001, '0 or >= 0.01'),
    ('globalizer', 'compute_threads', -1, 'parameter compute_threads'),
    ('sim_clock', 'rate', 0.0, 'parameter rate'),
    ('scanner', 'seed', -1, 'parameter seed: expected an integer in [0, 4294967295]'),
    ('scanner', 'decimate', 2.0, 'parameter decimate: expected an integer'),
    ('recorder', 'compression', 'lz4', "one of 'zstd', 'none'"),
    ('globalizer', 'output_topic', 'global points', 'parameter output_topic: expected a ROS '
                                                    'topic name'),
    ('recorder', 'topics', ['/ok', 'not ok'], 'parameter topics: expected ROS topic names'),
])
def test_invalid_values_are_refused_at_start(ctx, files, name, param, value, match):
    with pytest.raises(InputError) as e:
        node = _make(name, ctx, files, **{param: value})
        node.destroy_node()
    assert match in str(e.value)


@pytest.mark.parametrize('node, args, match', [
    ('sim_clock', ['rate:=0.0'], 'error: sim_clock: parameter rate: expected a float in '
                                 '(0, 1e6], got 0.0'),
    ('recorder', ['timestamp:=bogus'], "error: recorder: parameter timestamp: expected one of "
                                       "'header', 'receive', got 'bogus'"),
    ('player', ['bag:=x', 'rate:=0.0'], 'error: player: parameter rate'),
])
def test_a_refusal_at_start_is_one_error_line_and_exit_1(node, args, match):
    ros_args = [a for x in args for a in ('-p', x)]
    r = subprocess.run([sys.executable, '-m', f'lsmetro_ros.nodes.{node}', '--ros-args',
                        *ros_args], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(match), r.stderr


def test_every_node_main_gives_its_exit_code():
    for name in D.node_names():
        tree = ast.parse((ROOT / 'lsmetro_ros' / 'nodes' / f'{name}.py').read_text())
        tail = [n for n in tree.body if isinstance(n, ast.If)
                and ast.unparse(n.test) == "__name__ == '__main__'"]
        assert len(tail) == 1 and ast.unparse(tail[0].body[-1]) == 'raise SystemExit(main())', \
            name
        main = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == 'main')
        assert ast.unparse(main.returns) == 'int', name


def test_docs_tables_agree_with_the_descriptors(tmp_path):
    doc = ROOT / 'docs' / 'ros.md'
    assert D.check(doc) == []
    stale = tmp_path / 'ros.md'
    stale.write_text(doc.read_text().replace('| `max_pose_gap_s` | float | `3.0` |',
                                             '| `max_pose_gap_s` | float | `2.0` |'))
    assert any('globalizer' in p for p in D.check(stale))
    assert D.main(['--write', str(stale)]) == 0 and D.check(stale) == []


def test_field_builder_choices_are_core_fieldbuilds():
    from lsmetro_ros.core import fieldbuild
    from lsmetro_ros.nodes import field_builder

    assert field_builder.METHODS == fieldbuild.METHODS
    assert field_builder.DATUMS == fieldbuild.DATUMS


def _doc_topics(name):
    """(topic, direction, type, durability, depth) of node ``name``'s topic table in
    docs/ros.md, where the topic and type are named (not 'every topic ...')."""
    import re

    text = (ROOT / 'docs' / 'ros.md').read_text()
    section = text.split(f'### `{name}`\n', 1)[1].split('\n### ', 1)[0]
    rows = []
    for ln in section.splitlines():
        cells = [c.strip() for c in ln.strip('|').split('|')]
        if len(cells) != 4 or cells[0] in ('topic', '---'):
            continue
        topics = re.findall(r'`(/[^`]*)`', cells[0])
        if not topics or '/' not in cells[2]:
            continue
        pkg, typ = cells[2].split()[0].split('/')
        qos = cells[3]
        depth = {'clock': 1000, 'diagnostics': 100}.get(qos.split(':')[0]) or \
            int(re.findall(r'\d+', qos)[-1])
        rows.append((topics[0], cells[1].split()[0], f'{pkg}/msg/{typ}',
                     'transient_local' if qos.startswith('latched') else 'volatile', depth))
    return sorted(rows)


def _node_topics(node):
    from rclpy.qos import DurabilityPolicy

    def row(e, direction):
        t = e.msg_type
        d = 'transient_local' if e.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL \
            else 'volatile'
        return (e.topic_name, direction, f'{t.__module__.split(".")[0]}/msg/{t.__name__}', d,
                e.qos_profile.depth)

    own = {'/rosout', '/parameter_events'}
    rows = [row(p, 'out') for p in node.publishers if p.topic_name not in own] + \
        [row(s, 'in') for s in node.subscriptions if s.topic_name not in own]
    return sorted(r for r in rows if r[:2] != ('/clock', 'in') or r[4] != 1)  # rclpy's


@pytest.mark.parametrize('name', ['sim_clock', 'relay', 'globalizer', 'field_builder',
                                  'feature_node', 'player', 'recorder'])
def test_docs_topic_tables_are_the_nodes_topics(nodes, name):
    assert _doc_topics(name) == _node_topics(nodes[name])


@pytest.mark.parametrize('name', sorted(LIVE))
def test_params_files_hold_the_declared_defaults(name):
    import yaml

    path = ROOT / 'config' / 'params' / f'{name}.yaml'
    values = yaml.safe_load(path.read_text())['/**']['ros__parameters']
    specs = D.node_params(name)
    assert set(values) - ROS_OWN <= set(specs), f'{path}: not a parameter of {name}'
    for k, v in values.items():
        if k in specs:
            spec = specs[k]
            assert Parameter.Type.from_parameter_value(v) == \
                Parameter.Type.from_parameter_value(spec.default), f'{path}: {k} type'
            assert spec.problem(v) is None and v == spec.default, f'{path}: {k}'
