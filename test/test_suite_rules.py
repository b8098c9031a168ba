"""The suite's own rules (test/conftest.py): a test that uses DDS without the ``ros`` marker
fails at once, with a hint, and the same test with the marker passes."""
from pathlib import Path

import pytest

pytest_plugins = ['pytester']
pytestmark = pytest.mark.ros

INNER = '''
import pytest


def _init_rclpy():
    import rclpy
    from rclpy.context import Context

    c = Context()
    rclpy.init(context=c)
    rclpy.shutdown(context=c)


def test_unmarked():
    _init_rclpy()


@pytest.mark.ros
def test_marked():
    _init_rclpy()


def test_unmarked_without_dds():
    pass
'''


def test_dds_without_the_ros_marker_fails_with_a_hint(pytester):
    pytest.importorskip('rclpy')
    here = Path(__file__).parent
    pytester.makeconftest((here / 'conftest.py').read_text())
    pytester.makeini((here.parent / 'pytest.ini').read_text().replace('testpaths = test\n', ''))
    pytester.makepyfile(test_inner=INNER)
    r = pytester.runpytest_subprocess('-p', 'no:cacheprovider')
    r.assert_outcomes(passed=2, failed=1)
    r.stdout.fnmatch_lines(['*test_unmarked uses DDS: mark it `@pytest.mark.ros`*'])
    assert 'ROS_DOMAIN_ID is not an integral number' in r.stdout.str()
