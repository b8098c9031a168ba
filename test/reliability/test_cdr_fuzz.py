"""Property-based fuzzing of the hand-written CDR parsers (core/cdr.py) with hypothesis: any
bytes, random or a valid message mutated, give a CloudRejected (or a valid parse), never
another exception, in the parsers, in check_cloud and through the whole Globalizer."""
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lsmetro_ros.core.cdr import (
    CloudRejected,
    FieldInfo,
    build_pointcloud2_cdr,
    check_cloud,
    parse_pointcloud2_cdr,
    parse_pose_cdr,
    pose_with_covariance_cdr,
)
from lsmetro_ros.core.globalizer import Extrinsics, Globalizer, GlobalizerConfig
from lsmetro_ros.core.pose_buffer import check_pose

FUZZ = settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _valid_cloud(n=4):
    fields = [FieldInfo('x', 0, 7), FieldInfo('y', 4, 7), FieldInfo('z', 8, 7),
              FieldInfo('intensity', 12, 7)]
    msg, data = build_pointcloud2_cdr(stamp_ns=5_000_000, frame_id='scanner', fields=fields,
                                      n_points=n, point_step=16)
    data[:] = np.frombuffer(np.arange(n * 4, dtype='<f4').tobytes(), dtype=np.uint8)
    return bytes(msg)


CLOUD = _valid_cloud()
POSE = pose_with_covariance_cdr(stamp_ns=5_000_000, frame_id='tracker_1', T=np.eye(4),
                                covariance=np.eye(6) * 1e-10)


@st.composite
def mutated(draw, base):
    """A valid message cut, bit-flipped, overwritten with little-endian u32s (lengths,
    counts, offsets) and/or extended."""
    b = bytearray(base)
    for _ in range(draw(st.integers(0, 4))):
        kind = draw(st.sampled_from(['flip', 'u32', 'byte']))
        i = draw(st.integers(0, len(b) - 1))
        if kind == 'flip':
            b[i] ^= 1 << draw(st.integers(0, 7))
        elif kind == 'byte':
            b[i] = draw(st.integers(0, 255))
        elif i + 4 <= len(b):
            v = draw(st.sampled_from([0, 1, 2, 3, 7, 8, 12, 16, 255, 2**16, 2**31 - 1,
                                      2**32 - 1]) | st.integers(0, 2**32 - 1))
            b[i:i + 4] = int(v).to_bytes(4, 'little')
    cut = draw(st.integers(0, len(b)))
    return bytes(b[:cut]) + draw(st.binary(max_size=16))


def _parse_and_check(raw):
    try:
        h = parse_pointcloud2_cdr(raw)
        check_cloud(h, frame_id='scanner')
    except CloudRejected as e:
        assert e.reason
        return None
    return h


def _globalizer():
    ext = Extrinsics(np.eye(4), np.eye(6) * 1e-12, {'tracker_1': (np.eye(4), np.eye(6) * 1e-12)})
    return Globalizer(ext, GlobalizerConfig(), emit=lambda g: None)


@FUZZ
@given(st.binary(max_size=400))
def test_random_bytes_cloud(raw):
    _parse_and_check(raw)
    _parse_and_check(b'\x00\x01\x00\x00' + raw)


@FUZZ
@given(mutated(CLOUD))
def test_mutated_cloud_through_the_whole_pipeline(raw):
    h = _parse_and_check(raw)
    if h is not None:           # a layout that passed: its data is really there
        assert h.data_offset + h.data_nbytes <= len(raw)
    g = _globalizer()
    g.add_pose(0, 'tracker_1', [0, 0, 0], [0, 0, 0, 1], np.eye(6) * 1e-10)
    g.add_cloud(raw)            # never raises: published or counted
    g.add_pose(10_000_000, 'tracker_1', [0, 0, 0], [0, 0, 0, 1], np.eye(6) * 1e-10)
    g.flush()
    assert g.counters['published'] + g.cloud_drops() == 1


@FUZZ
@given(st.one_of(st.binary(max_size=400), mutated(POSE)))
def test_any_bytes_pose(raw):
    try:
        stamp, frame, p, q, cov = parse_pose_cdr(raw)
    except CloudRejected as e:
        assert e.reason == 'pose_malformed'
        return
    try:
        check_pose(stamp, frame, p, q, cov)
    except CloudRejected as e:
        assert e.reason.startswith('pose_')
