"""The path-following benchmark: its case families and the seeded generator of random cases.

Every file ``config/benchmark/*.yaml`` is one **family** of cases in the scenario format
(:mod:`dpf_control.analysis.scenario`): each variant is a case. The hand-written families cover the
paper's experiments, mixed line/arc paths, tight arcs, long straights, starts off the path and
at speed, and the plant effects (mass error, wheel friction, torque limit, sensor noise). The
``random_*`` families are written by :func:`random_family` from fixed seeds (regenerate with
``python -m dpf_control.analysis.benchmark``; a test checks that the shipped files are its output):

* a path of 2 to 5 segments starting at the origin heading east: lines of 2 to 8 m and arcs of
  radius 1.5 to 8 m turning 30 to 150 deg left or right, drawn independently;
* a desired speed of 0.5 to 2 m/s and a duration of ``length / speed + 15 s``;
* the start of base_link, by family: ``random_near`` within 1.5 m of the path's start (heading
  within 60 deg of the path's), ``random_away`` facing away (150 to 210 deg off), and
  ``random_normal`` along the path normal (90 deg off, either side);
* the nominal plant.

The ``plant_*`` families (also written here) run each plant effect of :data:`PLANT_FAMILIES`
on the cases of :data:`PLANT_BASES`; the ``traction`` family (:func:`traction_family`) runs
wheels that slip on poor floors, on both engines (``engine: native`` and ``mujoco``).

Every case stops at the end of its path (``stop_at_end: true``), so that "reached the end" and
the time to travel the path are defined for every controller.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path as FsPath
from typing import Any

import numpy as np
import yaml

from dpf_control.analysis.resources import config_dir

RANDOM_FAMILIES: dict[str, tuple[int, int]] = {
    'random_near': (1201, 140),
    'random_away': (1202, 35),
    'random_normal': (1203, 35),
}
"""Random families: ``name: (seed, number of cases)``."""

PLANT_FAMILIES: dict[str, dict[str, dict[str, Any]]] = {
    'plant_mass': {'x2': {'plant': {'m_c_factor': 2.0, 'm_w_factor': 2.0}},
                   'x0.5': {'plant': {'m_c_factor': 0.5, 'm_w_factor': 0.5}}},
    'plant_friction': {'f0.5': {'plant': {'wheel_friction': 0.5}},
                       'f2': {'plant': {'wheel_friction': 2.0}}},
    'plant_torque_limit': {'t30': {'plant': {'torque_limit': 30.0}},
                           't10': {'plant': {'torque_limit': 10.0}}},
    'plant_noise': {
        'low': {'noise': {'position': 0.005, 'yaw': 0.002, 'linear': 0.01, 'angular': 0.005,
                          'seed': 1}},
        'high': {'noise': {'position': 0.02, 'yaw': 0.01, 'linear': 0.05, 'angular': 0.02,
                           'seed': 2}}},
}
"""Plant effects: ``family: {level: scenario overrides}``, each level run on the
:data:`PLANT_BASES`. A new effect of the simulator (a delay, Coulomb friction) is one more entry
(and its key in the scenario format)."""

PLANT_BASES: dict[str, dict[str, Any]] = {
    'mixed': {'path': 'start 0 0 0; line 5; arc 3 90; line 4; arc -2 90; line 3; arc 2 -180',
              'desired_speed': 1.0, 'duration': 40.0,
              'initial': {'x': -1.0, 'y': 0.5, 'yaw_deg': 10.0}},
    'line_off': {'path': 'start 0 0 0; line 25', 'desired_speed': 1.5, 'duration': 30.0,
                 'initial': {'x': 0.0, 'y': 1.0, 'yaw_deg': 0.0}},
    'tight': {'path': 'start 0 0 0; line 3; arc 1.5 180; line 3; arc -1.5 180; line 3',
              'desired_speed': 1.0, 'duration': 35.0,
              'initial': {'x': 0.0, 'y': -0.3, 'yaw_deg': 0.0}},
}
"""The cases every plant effect is run on."""

TRACTION_FLOORS = (0.2, 0.4, 0.6)
"""Friction coefficients of the ``traction`` family's floors."""
TRACTION_BASES = ('mixed', 'tight')
"""The :data:`PLANT_BASES` the ``traction`` family runs on."""
TRACTION_MOTORS = 20.0
"""The ``traction`` family's motor torque limit (N m): what such a floor can carry, roughly."""


def traction_family() -> dict[str, Any]:
    """The scenario mapping of the ``traction`` family: wheels that slip on floors of
    :data:`TRACTION_FLOORS` (the controllers are not told the floor), 20 N m motors, each
    base case on the package's plant with slip (``engine: native``) and on MuJoCo."""
    variants = [{'name': f'{base}_mu{mu:g}_{engine}', **PLANT_BASES[base], 'engine': engine,
                 'plant': {'slip': True, 'mu': mu, 'torque_limit': TRACTION_MOTORS}}
                for base in TRACTION_BASES for mu in TRACTION_FLOORS
                for engine in ('native', 'mujoco')]
    return {'name': 'traction', 'description': 'slipping wheels: floors of mu '
            f'{", ".join(f"{mu:g}" for mu in TRACTION_FLOORS)} (not told to the controllers), '
            f'{TRACTION_MOTORS:g} N m motors, on {", ".join(TRACTION_BASES)}, both engines',
            'path': PLANT_BASES['mixed']['path'], 'desired_speed': 1.0, 'duration': 30.0,
            'controller': {'stop_at_end': True}, 'variants': variants}


def plant_family(name: str) -> dict[str, Any]:
    """The scenario mapping of plant family ``name``: every level on every base case."""
    variants = []
    for level, overrides in PLANT_FAMILIES[name].items():
        for base, case in PLANT_BASES.items():
            variants.append({'name': f'{base}_{level}', **case, **overrides})
    return {'name': name, 'description': f'plant effect {name.split("_", 1)[1]}: '
            f'{", ".join(PLANT_FAMILIES[name])} on {", ".join(PLANT_BASES)}',
            'path': PLANT_BASES['mixed']['path'], 'desired_speed': 1.0, 'duration': 30.0,
            'controller': {'stop_at_end': True}, 'variants': variants}


def _segments(rng: np.random.Generator) -> list[str]:
    out = []
    for _ in range(int(rng.integers(2, 6))):
        if rng.random() < 0.45:
            out.append(f'line {rng.uniform(2.0, 8.0):.2f}')
        else:
            radius = rng.uniform(1.5, 8.0)
            angle = rng.uniform(30.0, 150.0) * (1.0 if rng.random() < 0.5 else -1.0)
            out.append(f'arc {radius:.2f} {angle:.1f}')
    return out


def _start(rng: np.random.Generator, kind: str) -> dict[str, float]:
    if kind == 'random_near':
        offset = rng.uniform(-1.5, 1.5)
        along = rng.uniform(-1.0, 0.5)
        yaw = rng.uniform(-60.0, 60.0)
    elif kind == 'random_away':
        offset, along = rng.uniform(-1.0, 1.0), rng.uniform(-0.5, 0.5)
        yaw = rng.uniform(150.0, 210.0)
    else:
        offset, along = rng.uniform(-1.0, 1.0), rng.uniform(-0.5, 0.5)
        yaw = 90.0 if rng.random() < 0.5 else -90.0
    return {'x': round(along, 3), 'y': round(offset, 3), 'yaw_deg': round(yaw, 1)}


def random_family(name: str, seed: int, count: int) -> dict[str, Any]:
    """The scenario mapping of one random family (module docstring)."""
    from dpf_control.core.paths.pathspec import parse_spec_text

    rng = np.random.default_rng(seed)
    variants = []
    for i in range(count):
        spec = 'start 0 0 0; ' + '; '.join(_segments(rng))
        speed = round(float(rng.uniform(0.5, 2.0)), 2)
        initial = _start(rng, name)
        length = parse_spec_text(spec).length
        duration = math.ceil(length / speed + 15.0)
        variants.append({'name': f'{name}_{i:03d}', 'path': spec, 'desired_speed': speed,
                         'duration': float(duration), 'initial': initial})
    return {
        'name': name,
        'description': f'{count} random line/arc paths, start {name.split("_")[1]} '
                       f'(seed {seed}; dpf_control.analysis.benchmark)',
        'path': variants[0]['path'],
        'desired_speed': 1.0,
        'duration': 30.0,
        'controller': {'stop_at_end': True},
        'variants': variants,
    }


HEADER = ('# Generated by `python -m dpf_control.analysis.benchmark` '
          '(dpf_control/analysis/benchmark.py): do not edit.\n')


GENERATED = (*RANDOM_FAMILIES, *PLANT_FAMILIES, 'traction')
"""The families written by this module."""


def family_text(name: str) -> str:
    """The YAML text of generated family ``name`` as shipped."""
    if name in RANDOM_FAMILIES:
        data = random_family(name, *RANDOM_FAMILIES[name])
    elif name == 'traction':
        data = traction_family()
    else:
        data = plant_family(name)
    return HEADER + yaml.safe_dump(data, sort_keys=False, width=99)


def benchmark_dir() -> FsPath:
    """``config/benchmark`` (installed or in the source tree)."""
    return config_dir() / 'benchmark'


def family_files(folder: FsPath | None = None) -> list[FsPath]:
    """The family files of the suite, sorted by name."""
    return sorted((folder or benchmark_dir()).glob('*.yaml'))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='python -m dpf_control.analysis.benchmark',
                                     description='write the random benchmark families')
    parser.add_argument('--out', default=None, help='folder (default: config/benchmark)')
    args = parser.parse_args(argv)
    out = FsPath(args.out) if args.out else benchmark_dir()
    out.mkdir(parents=True, exist_ok=True)
    for name in GENERATED:
        (out / f'{name}.yaml').write_text(family_text(name), encoding='utf-8')
        print(out / f'{name}.yaml')
    return 0


if __name__ == '__main__':
    sys.exit(main())
