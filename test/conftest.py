"""Shared fixtures: an isolated ROS graph per test session, executors, spin helpers.

The ROS domain id is unique to this pytest process and discovery is restricted to localhost, so
parallel runs on one machine cannot cross-talk: each process (each pytest-xdist worker, see
setup.cfg) claims a free id by holding an exclusive lock on a file of its own for that id
(``$TMPDIR/dpf_control_ros_domains/<id>.lock``) as long as it runs, starting its search at an id
derived from its pid; a crashed process's lock goes with it. The nodes a test starts in
subprocesses inherit the id through ``ROS_DOMAIN_ID``.

Bytecode is cached even where PYTHONDONTWRITEBYTECODE is set: the tests start hundreds of
Python processes (the tools, the nodes), each of which would otherwise compile the package
anew (``__pycache__`` is ignored by git).
"""

from __future__ import annotations

import fcntl
import os
import sys
import tempfile
from pathlib import Path

DOMAIN_COUNT = 200
"""Domain ids used: 1 .. DOMAIN_COUNT (ROS 2 allows up to 232 on Linux with Fast DDS)."""


def _claim_domain_id() -> int:
    """The first id from a pid-derived start whose lock this process can take (held open)."""
    locks = Path(tempfile.gettempdir()) / 'dpf_control_ros_domains'
    locks.mkdir(exist_ok=True)
    start = os.getpid() % DOMAIN_COUNT
    for k in range(DOMAIN_COUNT):
        candidate = 1 + (start + k) % DOMAIN_COUNT
        handle = open(locks / f'{candidate}.lock', 'a')   # noqa: SIM115 - held until exit
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _HELD.append(handle)
        return candidate
    raise RuntimeError(f'all {DOMAIN_COUNT} ROS domain ids are taken by other test runs')


_HELD: list = []
DOMAIN_ID = _claim_domain_id()
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN_ID)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('PYTHONDONTWRITEBYTECODE', None)
sys.dont_write_bytecode = False

import pytest  # noqa: E402


@pytest.fixture
def ros_context():
    """A fresh rclpy Context on this session's domain; shut down and destroyed afterwards."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    try:
        yield context
    finally:
        context.try_shutdown()
        context.destroy()


@pytest.fixture
def executor(ros_context):
    """The EventsExecutor (SingleThreadedExecutor if unavailable) on ``ros_context``."""
    from dpf_control.ros.rosutil import make_executor

    ex = make_executor(ros_context)
    try:
        yield ex
    finally:
        for node in list(ex.get_nodes()):
            ex.remove_node(node)
            node.destroy_node()
        ex.shutdown(timeout_sec=1.0)
