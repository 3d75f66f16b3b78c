"""Starting and stopping ``dpf_controller`` and ``dpf_simulator`` as a person does.

A start-up error is one line ``PROG: error: ...`` and an exit code (2 for ROS arguments that
rcl refuses and unknown arguments, with argparse's usage; 1 for parameters the node refuses),
never a traceback. Integer literals for double parameters are taken (``-p
real_time_factor:=4``, ``initial_pose:=[1, 2, 0]``, ``real_time_factor: 4`` in a file, ``4`` in
``set_parameters``); a parameter that the node does not have is warned about with the closest
name. Ctrl-C of a running loop ends both nodes quietly with exit code 0.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest
import rclpy
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Float64MultiArray
from test_controller_node import path_msg

from dpf_control.core.paths.geometry import Line
from dpf_control.core.paths.path import GeometricPath, to_poses
from dpf_control.ros.controller_node import ControllerNode
from dpf_control.ros.qos import LATCHED
from dpf_control.ros.rosutil import call_service, spin_until
from dpf_control.ros.simulator_node import SimulatorNode

MODULES = {'dpf_controller': 'dpf_control.ros.controller_node',
           'dpf_simulator': 'dpf_control.ros.simulator_node'}
BROKEN_YAML = '/**/dpf_controller:\n  ros__parameters:\n    k_p: [1, \n'

STARTUP_ERRORS = [
    ('dpf_controller', ['--ros-args', '-p', 'k_p:=-1.0'], 1, 'k_p'),
    ('dpf_controller', ['--ros-args', '-p', 'mode:=fast'], 1, "mode must be one of"),
    ('dpf_controller', ['--ros-args', '-p', 'L:=-0.3'], 1, 'singular'),
    ('dpf_controller', ['--ros-args', '-p', 'mode:=1'], 1, "parameter 'mode'"),
    ('dpf_controller', ['--ros-args', '--params-file', '/nonexistent/c.yaml'], 2,
     "Couldn't parse params file"),
    ('dpf_controller', ['--ros-args', '--params-file', '{broken}'], 2,
     "Couldn't parse params file"),
    ('dpf_controller', ['--ros-args', '-r', 'odom'], 2, "Couldn't parse remap rule"),
    ('dpf_controller', ['--ros-args', '--bogus'], 2, 'unknown ROS argument(s): --bogus'),
    ('dpf_controller', ['--bogus'], 2, 'unrecognized arguments: --bogus'),
    ('dpf_simulator', ['--ros-args', '-p', 'real_time_factor:=-1'], 1, 'real_time_factor'),
    ('dpf_simulator', ['--ros-args', '-p', 'mode:=fast'], 1, 'parameter mode must be one of'),
    ('dpf_simulator', ['--ros-args', '-p', 'engine:=bullet'], 1, 'parameter engine'),
    ('dpf_simulator', ['--ros-args', '--params-file', '/nonexistent/s.yaml'], 2,
     "Couldn't parse params file"),
    ('dpf_simulator', ['--ros-args', '-r', '__ns:=r1'], 2, "Couldn't parse remap rule"),
    ('dpf_simulator', ['--ros-args', '--bogus'], 2, 'unknown ROS argument(s): --bogus'),
    ('dpf_simulator', ['--bogus'], 2, 'unrecognized arguments: --bogus'),
]


@pytest.mark.parametrize('prog,args,code,needle', STARTUP_ERRORS,
                         ids=[f'{p}-{" ".join(a[-2:])}' for p, a, _, _ in STARTUP_ERRORS])
def test_a_start_up_error_is_one_line_and_an_exit_code(prog, args, code, needle,
                                                       tmp_path) -> None:
    broken = tmp_path / 'broken.yaml'
    broken.write_text(BROKEN_YAML)
    argv = [a.format(broken=broken) for a in args]
    proc = subprocess.run([sys.executable, '-m', MODULES[prog], *argv], capture_output=True,
                          text=True, timeout=60, env=dict(os.environ))
    assert proc.returncode == code, proc.stderr
    assert 'Traceback' not in proc.stderr and 'FATAL' not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if not line.startswith('usage: ')
             and not line.startswith(' ')]
    assert len(lines) == 1 and lines[0].startswith(f'{prog}: error: '), proc.stderr
    assert needle in lines[0]
    assert proc.stderr.startswith('usage: ') == (code == 2)


def test_debug_shows_the_traceback_of_a_start_up_failure() -> None:
    proc = subprocess.run([sys.executable, '-m', MODULES['dpf_controller'], '--debug',
                           '--ros-args', '-p', 'mode:=fast'], capture_output=True, text=True,
                          timeout=60, env=dict(os.environ))
    assert proc.returncode == 1
    assert 'Traceback' in proc.stderr and proc.stderr.rstrip().endswith("got 'fast'")


# --- integer literals for doubles, misspelt names --------------------------------------------

@pytest.mark.ros
def test_integer_literals_are_taken_for_doubles(ros_context, executor, tmp_path) -> None:
    params = tmp_path / 'sim.yaml'
    params.write_text('/**/dpf_simulator:\n  ros__parameters:\n    real_time_factor: 4\n'
                      '    plant.torque_limit: 20\n')
    sim = SimulatorNode(context=ros_context, cli_args=[
        '--ros-args', '--params-file', str(params), '-p', 'initial_pose:=[1, 2, 0]',
        '-p', 'stop_time:=3'])
    executor.add_node(sim)
    assert sim.get_parameter('real_time_factor').value == 4.0
    assert sim.config.real_time_factor == 4.0 and sim.config.plant.torque_limit == 20.0
    assert sim.config.initial_pose == (1.0, 2.0, 0.0) and sim.config.stop_time == 3.0
    assert isinstance(sim.get_parameter('real_time_factor').value, float)
    ctl = ControllerNode(context=ros_context,
                         parameter_overrides=[Parameter('desired_speed', value=1),
                                              Parameter('k_p', value=2)])
    executor.add_node(ctl)
    assert ctl.desired_speed == 1.0 and ctl.get_parameter('k_p').value == 2.0
    # at run time, directly and through the parameter service
    results = sim.set_parameters([Parameter('real_time_factor', value=2),
                                  Parameter('initial_pose', value=[0, 1, 2])])
    assert all(r.successful for r in results), results
    assert sim.config.real_time_factor == 2.0 and sim.config.initial_pose == (0.0, 1.0, 2.0)
    client = ctl.create_client(SetParameters, '/dpf_controller/set_parameters')
    assert spin_until(executor, client.service_is_ready, 10.0)
    request = SetParameters.Request(parameters=[ParameterMsg(
        name='desired_speed', value=ParameterValue(type=ParameterType.PARAMETER_INTEGER,
                                                   integer_value=2))])
    response = call_service(executor, client, request, 10.0)
    assert response is not None and response.results[0].successful, response
    assert ctl.desired_speed == 2.0
    # a double for an integer is still refused, and so is an integer for a string
    assert not sim.set_parameters([Parameter('substeps', value=2.0)])[0].successful
    assert not ctl.set_parameters([Parameter('mode', value=1)])[0].successful


@pytest.mark.ros
def test_a_misspelt_parameter_is_warned_about_with_the_closest_name(ros_context,
                                                                    capfd) -> None:
    ctl = ControllerNode(context=ros_context,
                         parameter_overrides=[Parameter('k_pp', value=1.0),
                                              Parameter('desired_sped', value=0.5)])
    ctl.destroy_node()
    err = capfd.readouterr().err
    assert "parameter 'k_pp' is not a parameter of dpf_controller: ignored (did you mean " \
           "'k_p'?)" in err
    assert "parameter 'desired_sped' is not a parameter of dpf_controller: ignored (did you " \
           "mean 'desired_speed'?)" in err


# --- Ctrl-C ----------------------------------------------------------------------------------

def _start(prog: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', MODULES[prog]], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=dict(os.environ))


@pytest.mark.ros
@pytest.mark.timeout(240)
@pytest.mark.parametrize('round_', range(3))
def test_ctrl_c_of_a_running_loop_ends_both_nodes_quietly(ros_context, executor,
                                                          round_) -> None:
    """The loop runs at full speed (callbacks in progress all the time) when each node gets
    its SIGINT; neither logs an error or a traceback, both exit 0."""
    probe = rclpy.create_node('ctrl_c_probe', context=ros_context)
    executor.add_node(probe)
    torques: list[object] = []
    probe.create_subscription(Float64MultiArray, '/wheel_torques', torques.append, 1000)
    path_pub = probe.create_publisher(PathMsg, '/path', LATCHED)
    path_pub.publish(path_msg(to_poses(GeometricPath([Line((0.0, 0.0), (1000.0, 0.0))]))))
    speed_pub = probe.create_publisher(Float64, '/desired_speed', 10)
    procs = {prog: _start(prog) for prog in ('dpf_simulator', 'dpf_controller')}
    try:
        def running() -> bool:
            speed_pub.publish(Float64(data=1.0))
            return len(torques) >= 300
        assert spin_until(executor, running, 60.0), 'the loop did not start'
        first, second = ('dpf_simulator', 'dpf_controller')[::1 if round_ % 2 == 0 else -1]
        procs[first].send_signal(signal.SIGINT)
        out_first = procs[first].communicate(timeout=30)[0]
        procs[second].send_signal(signal.SIGINT)
        out_second = procs[second].communicate(timeout=30)[0]
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    for prog, out in ((first, out_first), (second, out_second)):
        assert procs[prog].returncode == 0, out
        for word in ('Traceback', 'FATAL', 'ERROR', 'Failed', 'Exception'):
            assert word not in out, f'{prog}: {out}'
