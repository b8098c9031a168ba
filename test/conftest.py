"""Test set-up: DDS on loopback, a ROS domain of each test worker's own, --runslow."""
import os

import pytest

# Before anything imports rclpy: keep discovery on loopback and give each xdist worker its
# own domain (a user-set ROS_DOMAIN_ID is the base), so parallel runs do not see each other.
# The workers of base b get 3b+1, 3b+2, ... (mod 101): runs with neighbouring bases (one
# per developer or CI job) keep disjoint worker domains, away from the bases themselves.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
_base = int(os.environ.get('ROS_DOMAIN_ID', '61'))
_worker = os.environ.get('PYTEST_XDIST_WORKER', 'gw0')
_index = int(''.join(c for c in _worker if c.isdigit()) or 0)
os.environ['ROS_DOMAIN_ID'] = str((3 * _base + 1 + _index) % 101)


def pytest_addoption(parser):
    parser.addoption('--runslow', action='store_true', default=False,
                     help='run the full-size reproductions (marked slow)')


def pytest_configure(config):
    if config.getoption('--runslow'):
        os.environ['LSMETRO_FULL'] = '1'


def pytest_collection_modifyitems(config, items):
    if config.getoption('--runslow'):
        return
    skip = pytest.mark.skip(reason='full-size reproduction: make test-full (reduced form runs)')
    for item in items:
        if 'slow' in item.keywords:
            item.add_marker(skip)


def full_size() -> bool:
    """True under `make test-full`: tests then use the paper-size runs."""
    return os.environ.get('LSMETRO_FULL') == '1'


def pytest_sessionfinish(session, exitstatus):
    """Free the shared memory of DDS processes the suite killed (their Fast DDS segments
    stay in /dev/shm otherwise; only segments with a dead owner are removed)."""
    if hasattr(session.config, 'workerinput'):
        return          # an xdist worker: the controller cleans once at the end
    from lsmetro_ros.io.dds_shm import clean

    gone = clean()
    if gone:
        mib = sum(s.size for s in gone) / 2**20
        print(f'\nconftest: removed {len(gone)} dead Fast DDS segment(s), {mib:.0f} MiB')
