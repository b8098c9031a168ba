"""AGV + robot: the robot's own pose is 0.3 mm-class (never good enough), settling, moving."""
import numpy as np
import pytest
import yaml

from lsmetro_ros.core.se3 import boxminus, invert
from lsmetro_ros.errors import FileFormatError
from lsmetro_ros.sim.cell import Cell
from lsmetro_ros.sim.robot import AgvRobot, build_motion
from lsmetro_ros.sim.scenario import config_dir, pose_from_xyz_rpy

ROBOT = config_dir() / 'instruments' / 'agv-robot.yaml'


def _plan(n_vp=150):
    rng = np.random.default_rng(0)
    vps = [{'name': f'vp{i}', 'look_at': np.array([1.0, 0.0, 0.5]) + 0.3 * rng.random(3),
            'direction': np.array([0.0, 0.0, 1.0]), 'up': np.array([1.0, 0.0, 0.0]),
            'offset_m': 0.0, 'scans': 1, 'frame': 'world'} for i in range(n_vp)]
    return {'timing': {'agv_drive_s': 10.0, 'robot_move_s': 2.0, 'settle_s': 1.0,
                       'dwell_s': 3.0, 'station_change_s': 30.0, 'scan_repeat_s': 1.0,
                       'start_s': 0.0},
            'stations': [{'name': 's1', 'carrier': 'agv_robot', 'tracker_station': None,
                          'survey': [], 'survey_repeats': 1, 'viewpoints': vps,
                          'pose': pose_from_xyz_rpy([0, -1, -0.5], [0, 0, 90])}]}


def test_robot_own_pose_error_is_absolute_accuracy():
    robot = AgvRobot(str(ROBOT))
    rig = {'T_flange_scanner': pose_from_xyz_rpy([0, 0.05, 0.25], [180, 0, 0])}
    motion = build_motion(_plan(), {}, rig, robot, 0.2, np.random.default_rng(1),
                          t_start_ns=0)
    errs = []
    for d in motion.dwells:
        T_agv_flange_true = invert(d.T_world_agv) @ d.T_world_scanner @ invert(
            rig['T_flange_scanner'])
        errs.append(boxminus(T_agv_flange_true, d.T_agv_flange_cmd))
    errs = np.array(errs)
    sigma = np.hypot(robot.absolute, robot.repeatability)     # 0.3 mm and 0.03 mm at k=2
    assert errs[:, :3].std(axis=0) == pytest.approx([sigma] * 3, rel=0.2)
    assert 0.1e-3 < np.linalg.norm(errs[:, :3], axis=1).mean() < 0.4e-3   # never um-class
    # the AGV stops centimetre-class away from its nominal station
    d0 = motion.dwells[0]
    assert 1e-4 < np.linalg.norm(d0.T_world_agv[:3, 3] - d0.T_world_agv_nominal[:3, 3]) < 0.05


def test_settling_and_moving_flag():
    cell = Cell('rlshs-sse', seed=4, grid_spacing_m=2e-3)
    m = cell.motion
    for d in m.dwells[:6]:
        t_rest = np.linspace(d.t_settled, d.t_leave - 1, 7).astype(np.int64)
        rest = [m.T_world_scanner(int(t)) for t in t_rest]
        assert all(np.array_equal(r, d.T_world_scanner) for r in rest)
        assert not any(m.moving(int(t)) for t in t_rest)
        settle = np.linspace(d.t_move1 + 1, d.t_settled - 1, 20).astype(np.int64)
        assert all(m.moving(int(t)) for t in settle)
        amp = [np.linalg.norm(boxminus(m.T_world_scanner(int(t)), d.T_world_scanner)[:3])
               for t in settle]
        assert 0 < max(amp) <= cell.robot.settle_amplitude * 1.0001
        for _, t_scan in d.scans:          # scans happen at rest
            assert d.t_settled < t_scan < d.t_leave and not m.moving(t_scan)
    ev = cell.events('agv_robot')
    assert [e.t_ns for e in ev] == sorted(e.t_ns for e in ev)
    moving = [e.payload['data'] for e in ev if e.topic == '/robot/moving']
    assert True in moving and False in moving
    odom = [e for e in ev if e.topic == '/agv/odom']
    assert odom and all(e.payload['frame_id'] == 'world' for e in odom)
    fl = [e for e in ev if e.topic == '/robot/flange_pose']
    assert fl and fl[0].payload['frame_id'] == 'agv'
    assert np.sqrt(fl[0].payload['covariance'][0, 0]) == pytest.approx(0.15e-3)


def test_wrong_robot_spec_refused(tmp_path):
    data = yaml.safe_load(ROBOT.read_text())
    data['robot']['repeatability_m'] = 1e-3
    p = tmp_path / 'robot.yaml'
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(FileFormatError, match=r"robot.repeatability_m': expected a repeatability "
                       "not larger than the absolute accuracy"):
        AgvRobot(str(p))
    del data['agv']
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(FileFormatError, match=r"key 'agv'"):
        AgvRobot(str(p))
