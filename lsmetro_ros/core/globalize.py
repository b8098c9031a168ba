"""Scanner clouds into the world frame: the former one-module API, kept importable.

The code lives in four modules by concern (issue 11):

* :mod:`lsmetro_ros.core.cdr`: the wire format (PointCloud2 and pose CDR, the PointField
  table, :func:`check_cloud`, :data:`REASONS`, :class:`CloudRejected`);
* :mod:`lsmetro_ros.core.pose_buffer`: :func:`check_pose`, :class:`PoseBuffer`;
* :mod:`lsmetro_ros.core.cloud_transform`: :class:`CloudTransformer`,
  :func:`point_cov_coefficients`;
* :mod:`lsmetro_ros.core.globalizer`: :class:`Globalizer` (the pipeline of the node and of
  ``lsmetro globalize``), :class:`Extrinsics`, :func:`scanner_pose_world`.

This module re-exports their public names, so that ``from lsmetro_ros.core import
globalize as G`` keeps working; new code imports from the modules above.
"""
from __future__ import annotations

from lsmetro_ros.core.cdr import (
    REASONS,
    CloudHeader,
    CloudRejected,
    FieldInfo,
    build_pointcloud2_cdr,
    check_cloud,
    parse_pointcloud2_cdr,
    parse_pose_cdr,
    pointcloud2_cdr_size,
    pose_with_covariance_cdr,
)
from lsmetro_ros.core.cloud_transform import CloudTransformer, point_cov_coefficients
from lsmetro_ros.core.globalizer import (
    Extrinsics,
    GlobalCloud,
    Globalizer,
    GlobalizerConfig,
    OutputBuffers,
    scanner_pose_world,
)
from lsmetro_ros.core.pose_buffer import PoseBuffer, PoseLookup, PoseSample, check_pose

__all__ = [
    'REASONS', 'CloudRejected', 'CloudHeader', 'FieldInfo', 'parse_pointcloud2_cdr',
    'build_pointcloud2_cdr', 'pointcloud2_cdr_size', 'check_cloud', 'CloudTransformer',
    'check_pose', 'PoseSample', 'PoseLookup', 'PoseBuffer', 'scanner_pose_world',
    'point_cov_coefficients', 'Extrinsics', 'GlobalizerConfig', 'GlobalCloud', 'Globalizer',
    'OutputBuffers', 'parse_pose_cdr', 'pose_with_covariance_cdr',
]
