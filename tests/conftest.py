"""Session-wide test setup: an isolated ROS domain per pytest run.

Every test run takes its own ``ROS_DOMAIN_ID`` (an flock on a per-id file, so concurrent
runs on one machine never share a domain) and loopback-only discovery. Child processes
inherit both through ``os.environ``.

The timing-sensitive suites (tests/integration, tests/reliability: ROS graphs, watchdogs,
signal deadlines) must not run beside other tests: ``.ci/run`` runs everything else in two
pytest-xdist workers, then those two alone, in order. Under xdist each worker is such a
run (its own domain), every module is one xdist group (its module-scoped fixtures are built
once) but for the long CLI runs of tests/e2e, which are shared out one by one, and the
timing-sensitive suites, if selected, are one group (one worker, in order).
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

import pytest

#: the `ucm_graph` fixture (also registered by an installed ucm_bringup: a no-op then)
pytest_plugins = ['ucm_bringup.testing']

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
    # a slow or loaded host may take minutes to build a graph (first JIT compiles of a
    # kernel): runs wait for their nodes, not for a wall-clock time (tests that check the
    # ready timeout pass --ready-timeout, which wins)
    os.environ.setdefault('UCM_READY_TIMEOUT', '900')
    repo = Path(__file__).resolve().parents[1]
    os.environ.setdefault('AMENT_PREFIX_PATH', str(repo / '.venv'))


def pytest_unconfigure(config: pytest.Config) -> None:
    """Release this run's domain (closing the lock file unlocks it) before exit."""
    global _held_lock
    if _held_lock is not None:
        _held_lock.close()
        _held_lock = None


#: suites with deadlines (ROS graphs, watchdogs, signals), the second part of ``.ci/run``
_SERIAL_DIRS = ('integration', 'reliability')
#: suites of independent long runs (no module-scoped fixtures): no group, test by test
_SPLIT_DIRS = ('e2e',)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not config.pluginmanager.hasplugin('xdist'):
        return
    tests = Path(__file__).resolve().parent
    for item in items:
        try:
            parts = Path(item.path).resolve().relative_to(tests).parts
        except ValueError:
            continue
        if parts[0] in _SPLIT_DIRS:
            continue
        group = 'serial' if parts[0] in _SERIAL_DIRS else '/'.join(parts)
        item.add_marker(pytest.mark.xdist_group(group))


@pytest.fixture(scope='session')
def ros_domain_id() -> int:
    """The ROS_DOMAIN_ID this test run owns."""
    return int(os.environ['ROS_DOMAIN_ID'])
