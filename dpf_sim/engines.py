"""The engines a simulator can step, by name: :func:`make_engine`.

``native`` is the package's own plant (:class:`~dpf_sim.engine.NativeEngine`, the reference
and the default); ``mujoco`` the MuJoCo contact simulation
(:class:`~dpf_sim.mujoco_engine.MujocoEngine`), imported only when asked for, so that the
package imports without MuJoCo installed.
"""

from __future__ import annotations

import importlib
from typing import Any

from dpf_sim.engine import Engine, NativeEngine
from dpf_sim.params import PlantOptions, RobotParams

ENGINES = ('native', 'mujoco')
"""The engine names :func:`make_engine` knows (the simulator's ``engine`` parameter)."""


def make_engine(name: str, params: RobotParams, options: PlantOptions | None = None,
                substeps: int = 1, **kw: Any) -> Engine:
    """The engine ``name`` for ``params`` and ``options``.

    ``substeps``: RK4 steps a control period for ``native``; the fewest MuJoCo steps a period for
    ``mujoco`` (which takes more where the period is longer than its ``timestep``). ``kw`` go to
    the engine's constructor (``mujoco``: ``mu``, ``model_options``; ``native``: none). An
    unknown name is a ``ValueError`` naming the choices; ``mujoco`` without the package an
    ``ImportError`` saying what to install.
    """
    if name == 'native':
        if kw:
            raise TypeError(f'engine native takes no options, got {sorted(kw)}')
        return NativeEngine(params, options, substeps=substeps)
    if name == 'mujoco':
        try:
            module = importlib.import_module('dpf_sim.mujoco_engine')
        except ModuleNotFoundError as err:
            if err.name != 'mujoco':
                raise
            raise ImportError("engine 'mujoco' needs the mujoco package (the pin in "
                              "requirements.txt: pip install -r requirements.txt)") from err
        return module.MujocoEngine(params, options, substeps=substeps, **kw)
    raise ValueError(f'unknown engine {name!r}; choices: {", ".join(ENGINES)}')
