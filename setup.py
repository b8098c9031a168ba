"""ament_python package lsmetro_ros.

On a full ROS 2 install: ``colcon build --packages-select lsmetro_ros`` then
``ros2 run lsmetro_ros <node>``.  Without one: ``pip install -e .[ros]`` brings the
Kilted rclpy wheels from the package index (the ``ros`` extra, pinned), so that a user
with a sourced ROS 2 install is never shadowed by wheels.
"""
from glob import glob

from setuptools import find_packages, setup

package_name = 'lsmetro_ros'

NODES = [
    'laser_tracker', 'igps', 'scanner', 'agv_robot', 'sim_clock', 'recorder',
    'globalizer', 'player', 'relay', 'field_builder', 'feature_node',
]

ROS_WHEELS = [
    'ros-rclpy==9.1.2',
    'ros-rmw-fastrtps-cpp==9.3.3',
    'ros-std-msgs==5.5.1',
    'ros-sensor-msgs==5.5.1',
    'ros-geometry-msgs==5.5.1',
    'ros-nav-msgs==5.5.1',
    'ros-diagnostic-msgs==5.5.1',
    'ros-visualization-msgs==5.5.1',
    'ros-rosgraph-msgs==2.3.0',
    'ros-builtin-interfaces==2.3.0',
]

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch_scripts/*.py')),
        ('share/' + package_name + '/config/scenarios', glob('config/scenarios/*.yaml')),
        ('share/' + package_name + '/config/params', glob('config/params/*.yaml')),
        ('share/' + package_name + '/config/instruments', glob('config/instruments/*.yaml')),
        ('share/' + package_name + '/config/graphs', glob('config/graphs/*.yaml')),
        ('share/' + package_name + '/config/dds', glob('config/dds/*.xml')),
        ('share/' + package_name + '/config/verify', glob('config/verify/*.yaml')),
    ],
    package_data={package_name: ['data/**/*']},
    include_package_data=True,
    python_requires='>=3.11',  # the ROS 2 Kilted wheels; ruff targets py311 (datetime.UTC)
    install_requires=[
        'numpy>=1.26',
        'scipy>=1.11',
        'pyyaml>=6',
        'open3d>=0.18',
        'rosbags>=0.10',
        'mcap>=1.1',
        'mcap-ros2-support>=0.5',
        'matplotlib>=3.7',
        'psutil>=5.9',
        'numba>=0.60',
    ],
    extras_require={
        'ros': ROS_WHEELS,
        'dev': ['pytest>=8', 'pytest-xdist>=3.5', 'pytest-timeout>=2.3', 'ruff>=0.5',
                'mypy>=1.10', 'scipy-stubs', 'types-PyYAML', 'pre-commit>=3',
                'import-linter>=2.1', 'hypothesis>=6', 'colcon-common-extensions>=0.3'],
    },
    zip_safe=True,
    maintainer='lsmetro_ros developers',
    maintainer_email='lsmetro@example.org',
    description='Large-scale metrology on ROS 2 (laser tracker / iGPS + scanner).',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'lsmetro = lsmetro_ros.cli:main',
        ] + [f'{n} = lsmetro_ros.nodes.{n}:main' for n in NODES],
    },
)
