"""Session-wide test setup: an isolated ROS domain per pytest run.

Every test run takes its own ``ROS_DOMAIN_ID`` (an flock on a per-id file, so concurrent
runs on one machine never share a domain) and loopback-only discovery. Child processes
inherit both through ``os.environ``.

Under pytest-xdist (``.ci/run``: ``-n 2 --dist loadgroup``) each worker is such a run (its
own domain), the ROS-graph suites (tests/integration, tests/reliability) stay in one group
run in order by one worker, and every other module is one group, so its module-scoped
fixtures are built once.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

import pytest

_LOCK_DIR = Path(os.environ.get('TMPDIR', '/tmp')) / 'ucm_ros_domains'
_held_lock = None


def _acquire_domain_id() -> int:
    """Lock the first free domain id in 1..100 for this process and return it."""
    global _held_lock
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    start = os.getpid() % 100
    for offset in range(100):
        domain = 1 + (start + offset) % 100
        handle = open(_LOCK_DIR / f'{domain}.lock', 'w')  # noqa: SIM115 (held for the run)
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _held_lock = handle
        return domain
    raise RuntimeError('no free ROS_DOMAIN_ID in 1..100 for this test run')


def pytest_configure(config: pytest.Config) -> None:
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    # tests follow runs by their progress lines: one a second, not the default one per 5 s
    os.environ.setdefault('UCM_PROGRESS_INTERVAL', '1')
    os.environ['ROS_DOMAIN_ID'] = str(_acquire_domain_id())
    repo = Path(__file__).resolve().parents[1]
    os.environ.setdefault('AMENT_PREFIX_PATH', str(repo / '.venv'))


#: suites whose tests start ROS graphs with watchdogs and timeouts: one worker, in order
_SERIAL_DIRS = ('integration', 'reliability')


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not config.pluginmanager.hasplugin('xdist'):
        return
    tests = Path(__file__).resolve().parent
    for item in items:
        try:
            parts = Path(item.path).resolve().relative_to(tests).parts
        except ValueError:
            continue
        group = 'ros_graph' if parts[0] in _SERIAL_DIRS else '/'.join(parts)
        item.add_marker(pytest.mark.xdist_group(group))


@pytest.fixture(scope='session')
def ros_domain_id() -> int:
    """The ROS_DOMAIN_ID this test run owns."""
    return int(os.environ['ROS_DOMAIN_ID'])
