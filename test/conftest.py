"""Shared fixtures: an isolated ROS graph per test session, executors, spin helpers.

The ROS domain id is unique to this pytest process and discovery is restricted to localhost, so
parallel runs on one machine cannot cross-talk. A plain run derives it from its pid. Under
pytest-xdist (``-n``, see setup.cfg) each worker is a process of its own and takes the id of
the run's controlling process (its parent's pid) plus its worker number, so the workers of one
run never share a domain; the nodes a test starts in subprocesses get the worker's id.

Bytecode is cached even where PYTHONDONTWRITEBYTECODE is set: the tests start hundreds of
Python processes (the tools, the nodes), each of which would otherwise compile the package
anew (``__pycache__`` is ignored by git).
"""

from __future__ import annotations

import os
import sys

DOMAIN_COUNT = 200
"""Domain ids used: 1 .. DOMAIN_COUNT (ROS 2 allows up to 232 on Linux with Fast DDS)."""


def _domain_id() -> int:
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')     # 'gw0', 'gw1', ...
    if worker.startswith('gw') and worker[2:].isdigit():
        count = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1'))
        return 1 + (os.getppid() * count + int(worker[2:])) % DOMAIN_COUNT
    return 1 + os.getpid() % DOMAIN_COUNT


DOMAIN_ID = _domain_id()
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
