"""Test set-up: DDS on loopback, a ROS domain of each test worker's own, --runslow, and
DDS only in tests marked ``ros``."""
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
os.environ['ROS_DOMAIN_ID'] = _DOMAIN = str((3 * _base + 1 + _index) % 101)
# A test that is not marked ``ros`` runs with this ROS_DOMAIN_ID, which rcl refuses ("not an
# integral number"): a DDS test without the marker fails at once, in-process and in any
# node it starts, instead of slipping into the unit tier (`-m "not ros"`).
NOT_ROS = 'unset-in-tests-not-marked-ros'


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


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    """Before the test's fixtures: its ROS domain, or none when it is not marked ``ros``."""
    os.environ['ROS_DOMAIN_ID'] = _DOMAIN if item.get_closest_marker('ros') else NOT_ROS


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Say what to do when a test not marked ``ros`` failed because it used DDS."""
    outcome = yield
    rep = outcome.get_result()
    if rep.failed and 'ROS_DOMAIN_ID is not an integral number' in str(rep.longrepr):
        rep.sections.append(('lsmetro conftest', f'{item.nodeid} uses DDS: mark it '
                             '`@pytest.mark.ros` (pytest.ini)'))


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
