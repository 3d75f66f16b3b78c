"""Shared fixtures: an isolated ROS graph per test session, executors, spin helpers.

The ROS domain id is unique to this pytest process (derived from its pid) and discovery is
restricted to localhost, so parallel runs on one machine cannot cross-talk.
"""

from __future__ import annotations

import os

DOMAIN_ID = 1 + os.getpid() % 200
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN_ID)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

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
