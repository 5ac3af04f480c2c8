"""Shared pytest set-up: DDS isolation for every test and every process a test starts.

The environment is fixed here, at import, because conftest.py is imported before
any test module and so before anything imports rclpy, which reads these
variables once when its context starts. The caller's shell is never relied on.
"""

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent


def _run_domain_id() -> str:
    """Return the ROS domain id of this test run.

    ``AUV_RECONFIG_DOMAIN_ID`` pins it; otherwise it is derived from the PID so that
    concurrent runs on one machine do not see each other. 1..100 stays inside the
    Linux default port range (0..101) and off the default domain 0.
    """
    pinned = os.environ.get('AUV_RECONFIG_DOMAIN_ID')
    if pinned:
        if not pinned.isdigit() or int(pinned) > 100:
            raise ValueError(f'AUV_RECONFIG_DOMAIN_ID must be an integer 0..100, got {pinned!r}')
        return pinned
    return str(os.getpid() % 100 + 1)


DDS_ENV = {
    'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
    'ROS_DOMAIN_ID': _run_domain_id(),
}
os.environ.update(DDS_ENV)


@pytest.fixture
def ros_env() -> dict[str, str]:
    """Environment for subprocesses: this process's, with the run's DDS isolation."""
    env = dict(os.environ)
    env.update(DDS_ENV)
    return env


@pytest.fixture
def procs():
    """Bring-up processes a system test started; whatever happened, none survives it."""
    from system_run import stop

    started = []
    yield started
    for p in started:
        stop(p)


@pytest.fixture
def context():
    """A fresh rclpy context for in-process nodes, shut down afterwards."""
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)
