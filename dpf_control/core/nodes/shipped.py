"""The shipped parameter files, written from the nodes' tables (``make params``; a test compares
them with ``config/``)."""

from __future__ import annotations

from dpf_control.core.nodes.controller_params import NODE_NAME as CONTROLLER
from dpf_control.core.nodes.controller_params import NODE_SPECS, YAML_HEADER
from dpf_control.core.nodes.sim_params import NODE_NAME as SIMULATOR
from dpf_control.core.nodes.sim_params import SIM_SPECS
from dpf_control.core.nodes.sim_params import YAML_HEADER as SIM_HEADER
from dpf_control.core.param_spec import yaml_text


def shipped_files() -> dict[str, str]:
    """``{file name in config/: text}`` of the parameter files written from the tables."""
    return {
        'controller.yaml': yaml_text(CONTROLLER, NODE_SPECS, YAML_HEADER),
        'sim.yaml': yaml_text(SIMULATOR, SIM_SPECS, SIM_HEADER, nested=True),
    }
