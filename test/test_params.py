"""Parameter specs: the shipped YAML files are the tables' text, and rclpy enforces the
descriptors (type, range, read-only) before the nodes see a value."""

from __future__ import annotations

import math

import pytest
import rclpy
import yaml
from rclpy.parameter import Parameter

from dpf_control.analysis.resources import config_file
from dpf_control.core.nodes.controller_params import (
    DEFAULTS,
    NODE_SPECS,
    SPEC_TABLE,
    config_from_values,
)
from dpf_control.core.nodes.shipped import shipped_files
from dpf_control.core.nodes.sim_params import SIM_SPECS
from dpf_control.core.nodes.sim_params import SPEC_TABLE as SIM_TABLE
from dpf_control.core.param_spec import ParamSpec, yaml_text
from dpf_control.ros.controller_node import ControllerNode
from dpf_control.ros.simulator_node import SimulatorNode, build_config
from dpf_control.tools import params as params_tool

pytestmark = pytest.mark.ros


@pytest.mark.parametrize('name', ['controller.yaml', 'sim.yaml'])
def test_shipped_yaml_is_written_from_the_table(name: str) -> None:
    """Fails when config/<name> and its table disagree: run `make params`."""
    assert config_file(name).read_text() == shipped_files()[name], 'run: make params'


@pytest.mark.parametrize(('name', 'specs', 'node'), [
    ('controller.yaml', NODE_SPECS, 'dpf_controller'), ('sim.yaml', SIM_SPECS, 'dpf_simulator')])
def test_yaml_values_are_the_defaults_with_their_types(name, specs, node) -> None:
    data = yaml.safe_load(shipped_files()[name])[f'/**/{node}']['ros__parameters']
    flat = {}
    for key, value in data.items():
        if isinstance(value, dict):   # sim.yaml's groups
            flat.update({f'{key}.{k}': v for k, v in value.items()})
        else:
            flat[key] = value
    assert list(flat) == [s.name for s in specs]
    for spec in specs:
        assert flat[spec.name] == spec.default, spec.name
        assert type(flat[spec.name]) is type(spec.default), spec.name


def test_check_and_regenerate(tmp_path, capsys) -> None:
    for name, text in shipped_files().items():
        (tmp_path / name).write_text(text)
    assert params_tool.main(['--check', '--config-dir', str(tmp_path)]) == 0
    edited = (tmp_path / 'sim.yaml').read_text().replace('b: 0.75', 'b: 0.8')
    (tmp_path / 'sim.yaml').write_text(edited)
    assert params_tool.main(['--check', '--config-dir', str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert 'out of date' in err and 'sim.yaml' in err and 'controller.yaml' not in err
    assert params_tool.main(['--config-dir', str(tmp_path)]) == 0     # regenerates
    assert (tmp_path / 'sim.yaml').read_text() == shipped_files()['sim.yaml']


def test_yaml_text_writes_floats_that_stay_floats() -> None:
    specs = [ParamSpec('small', 1e-05, 'a small number'), ParamSpec('g.big', 1e300, 'big'),
             ParamSpec('g.inf', math.inf, 'no limit'), ParamSpec('s', "it's", 'quoted')]
    text = yaml_text('n', specs, nested=True)
    values = yaml.safe_load(text)['/**/n']['ros__parameters']
    assert values == {'small': 1e-05, 'g': {'big': 1e300, 'inf': math.inf}, 's': "it's"}


def test_spec_checks_its_default() -> None:
    with pytest.raises(ValueError, match='outside the range'):
        ParamSpec('x', 2.0, '', 0.0, 1.0)
    with pytest.raises(ValueError, match='both bounds'):
        ParamSpec('x', 2.0, '', 0.0)
    with pytest.raises(ValueError, match='not in'):
        ParamSpec('x', 'c', '', choices=('a', 'b'))


# --- rclpy enforces the descriptors ------------------------------------------------------------

def test_descriptors_carry_the_specs(ros_context) -> None:
    ctl = ControllerNode(context=ros_context)
    sim = SimulatorNode(context=ros_context)
    try:
        for node, table in ((ctl, SPEC_TABLE), (sim, SIM_TABLE)):
            for name, spec in table.items():
                d = node.describe_parameter(name)
                assert d.description == spec.description and d.read_only == spec.read_only
                ranges = list(d.floating_point_range) + list(d.integer_range)
                if spec.low is None:
                    assert ranges == [], name
                else:
                    (r,) = ranges
                    assert (r.from_value, r.to_value) == (spec.low, spec.high), name
    finally:
        ctl.destroy_node()
        sim.destroy_node()


@pytest.mark.parametrize(('name', 'value', 'reason'), [
    ('k_p', -1.0, 'out of range'),
    ('k_p', math.nan, 'out of range'),
    ('k_p', math.inf, 'out of range'),
    ('speed_plan_margin', 1.001, 'out of range'),
    ('state_decimation', 0, 'out of range'),
    ('follow_exit_angle_deg', 91.0, 'out of range'),
    ('k_p', 'one', 'type'),       # a string for a double (an integer is taken: 1 -> 1.0)
    ('state_decimation', 2.0, 'type'),   # a double for an integer
    ('managed', True, 'read-only'),
])
def test_controller_refuses_bad_values_and_keeps_the_old(ros_context, name, value,
                                                         reason) -> None:
    ctl = ControllerNode(context=ros_context)
    try:
        old = ctl.get_parameter(name).value
        result = ctl.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and reason in result.reason
        assert ctl.get_parameter(name).value == old
        assert ctl.controller.config == config_from_values(DEFAULTS)
    finally:
        ctl.destroy_node()


def test_rclpy_range_tolerance_is_backed_by_the_nodes_own_check(ros_context) -> None:
    """rclpy's FloatingPointRange accepts a value within a relative 1e-6 of a bound (its
    edge test, ``math.isclose``): such a value gets past rclpy, and the node's validation
    refuses it; a value further out is refused by rclpy itself."""
    ctl = ControllerNode(context=ros_context)
    sim = SimulatorNode(context=ros_context)
    try:
        near = 1.0 + 5e-7                     # just beyond speed_plan_margin's bound 1
        result = ctl.set_parameters([Parameter('speed_plan_margin', value=near)])[0]
        assert not result.successful and 'speed_plan_margin must be in (0, 1]' in result.reason
        assert ctl.get_parameter('speed_plan_margin').value == 0.7
        result = ctl.set_parameters([Parameter('speed_plan_margin', value=1.0 + 2e-6)])[0]
        assert not result.successful and 'out of range' in result.reason
        # the lower bound 0 has no tolerance (relative to 0): -1e-300 is out of range
        result = ctl.set_parameters([Parameter('k_p', value=-1e-300)])[0]
        assert not result.successful and 'out of range' in result.reason
        # on the bound: accepted by rclpy, refused by the node where it is open ("> 0")
        result = ctl.set_parameters([Parameter('k_p', value=0.0)])[0]
        assert not result.successful and 'gain k_p must be in (0, 10000]' in result.reason
        assert ctl.set_parameters([Parameter('speed_plan_margin', value=1.0)])[0].successful
        assert ctl.controller.config.speed_plan_margin == 1.0        # applied (post-set)
        # an infinite upper bound: inf is its edge, accepted (command_timeout: none)
        assert sim.set_parameters([Parameter('command_timeout', value=math.inf)])[0].successful
        assert sim.config.command_timeout == math.inf
        result = sim.set_parameters([Parameter('command_timeout', value=math.nan)])[0]
        assert not result.successful and 'out of range' in result.reason
    finally:
        ctl.destroy_node()
        sim.destroy_node()


@pytest.mark.parametrize(('name', 'value', 'reason'), [
    ('noise.position', 101.0, 'out of range'),
    ('noise.position', -0.1, 'out of range'),
    ('noise.seed', -1, 'out of range'),
    ('initial_speed', math.nan, 'out of range'),
    ('real_time_factor', 1e5, 'out of range'),
    ('robot.m_c', 10.0, 'read-only'),
])
def test_simulator_refuses_bad_values_and_keeps_the_old(ros_context, name, value,
                                                        reason) -> None:
    sim = SimulatorNode(context=ros_context)
    try:
        old, config = sim.get_parameter(name).value, sim.config
        result = sim.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and reason in result.reason
        assert sim.get_parameter(name).value == old and sim.config == config
    finally:
        sim.destroy_node()


def test_simulator_defaults_build_its_config() -> None:
    config = build_config({s.name: s.default for s in SIM_SPECS})
    assert config.plant.torque_limit == math.inf      # 0: no limit


def test_float_ranges_have_no_step_because_rclpy_checks_it_relative_to_the_value(
        ros_context) -> None:
    """rclpy's step check allows a relative 1e-6 of the value: near the range's start it
    refuses a value between two steps, far from it it accepts one. A step would promise a
    grid it does not keep, so the specs' float ranges have none."""
    from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor

    from dpf_control.ros.ros_params import descriptor

    node = rclpy.create_node('step_quirk', context=ros_context)
    try:
        node.declare_parameter('x', 0.0, ParameterDescriptor(floating_point_range=[
            FloatingPointRange(from_value=0.0, to_value=1e7, step=0.1)]))
        assert node.set_parameters([Parameter('x', value=0.3)])[0].successful  # 3 * 0.1
        assert not node.set_parameters([Parameter('x', value=0.35)])[0].successful
        assert node.set_parameters([Parameter('x', value=1e6 + 0.05)])[0].successful   # !
    finally:
        node.destroy_node()
    for spec in (*NODE_SPECS, *SIM_SPECS):
        for r in descriptor(spec).floating_point_range:
            assert r.step == 0.0, spec.name
        for r in descriptor(spec).integer_range:
            assert r.step == 1, spec.name
