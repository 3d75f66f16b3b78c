"""A second, independent plant: the platform as a MuJoCo contact simulation (an
:class:`~dpf_sim.engine.Engine`).

The model (:func:`mjcf`) is generated from the same :class:`~dpf_sim.params.RobotParams` and
:class:`~dpf_sim.params.PlantOptions` as the native plant, but nothing of eq. (12) is used: the
chassis is a free rigid body, the wheels are bodies on hinges that touch a floor with Coulomb
friction, and the rolling constraints (1)-(3) hold only as far as friction enforces them.

* **Chassis** ``base_link``: its frame is ``P_o`` (the midpoint of the driving-wheel axis, at
  axle height ``r``); mass ``m_c`` at ``P_c = (d, 0, com_height)`` with ``I_c`` about the
  vertical; roll and pitch inertias of a plate ``a`` by ``2 b`` (``I_c`` split in the ratio of
  the sides, the perpendicular axis theorem) ``chassis_thickness`` thick.
* **Wheels** at ``(0, -+b, 0)`` (right, left): mass ``m_w``, inertia ``I_w`` about the axle
  (``y``) and ``I_m`` about a diameter; a hinge with viscous damping ``wheel_friction`` and dry
  friction ``coulomb_friction`` (MuJoCo's ``frictionloss``, a dry-friction constraint, where
  the native plant smooths it with ``tanh``); the tyre a sphere of radius ``r``: one contact
  point under the axle, friction ``mu`` on an elliptic cone, no torsional or rolling friction.
* **Motors** on the hinges: the speed-torque curve of a DC motor with a current limit
  (:func:`motor_torque`), stall torque ``torque_limit``, no-load wheel rate ``no_load_speed``;
  recomputed at every MuJoCo step from the wheel rate and the held (delayed) command.
* **Casters**: four frictionless spheres at ``(+-a/2, +-b)``. The pair on the side of the centre
  of mass (front if ``s_x >= 0``) touches the floor; the other pair is ``caster_clearance``
  above it and only touches when the platform pitches. The static loads are so defined: the
  casters on the centre-of-mass side carry ``g s_x / (a/2)``, the axle the rest
  (:func:`static_loads`). A frictionless sphere is what a swivelling caster is to the planar
  motion once it has turned to trail (weight, no horizontal force), without the swivel
  dynamics and contacts of its own.
* **Payload** (``payload_*`` of the options): a body fixed on the chassis at ``(x_p, y_p, 0)``
  with its mass and equal principal inertias ``payload_inertia``.

**Sliding.** MuJoCo's friction is soft: a contact's friction force drives its slip velocity
``s`` towards the reference ``-b s`` (``b = 2 / contact_timeconst``), and a contact that slides
(the force on the cone's edge) is pushed apart in proportion to how far it falls short of that
reference (its convex model can only slide with some normal motion). A wheel spinning metres
per second faster than the floor then hops, and its traction chatters. So before each step
the engine sets the wheel contacts' reference to ``b = min(2 / contact_timeconst,
slip_accel / |s|)`` from the wheel's slip velocity ``s`` (longitudinal and lateral): MuJoCo's
own below ``|s| = slip_accel contact_timeconst / 2`` (about 1 cm/s, so grip is MuJoCo's), a
reference deceleration of at most ``slip_accel`` beyond. The friction force while sliding is
still ``mu N`` (MuJoCo's cone).

What the engine observes: the pose and twist of the chassis body (``v_lat``, base_link's
lateral speed, is not zero while the wheels slide), the wheel hinges' angles and rates, and as
``effort`` the mean torque the motors applied over the last period.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, fields

import mujoco
import numpy as np

from dpf_sim.engine import DIVERGED, Observation
from dpf_sim.model import mass_properties
from dpf_sim.params import CommandDelay, PlantOptions, RobotParams, check_finite

GRAVITY = 9.81
"""Gravitational acceleration of the model (m/s^2)."""

MAX_TORQUE = 1e10
"""A command beyond this (N m; MuJoCo's ``mjMAXVAL``, past which it ignores a control) counts
as diverged, as does a non-finite one."""

_UNSTABLE = [int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                              mujoco.mjtWarning.mjWARN_BADQACC)]
"""MuJoCo's warnings for a state it found non-finite or huge (and reset to the model's origin)."""

WHEELS = ('right', 'left')

_log = logging.getLogger(__name__)


def _warn(message: str) -> None:
    _log.warning('MuJoCo: %s', message)


def route_warnings() -> None:
    """Send MuJoCo's warnings to this module's logger, unless a handler is set already (its
    default prints them and appends them to ``MUJOCO_LOG.TXT`` in the working directory)."""
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_warn)


@dataclass(frozen=True)
class MujocoOptions:
    """What the MuJoCo model adds to the robot and the plant options (SI units).

    ``no_load_speed``: wheel rate (rad/s) at which the motor torque has fallen to zero (``inf``:
    a flat limit ``torque_limit``); the default, 150 rad/s (22.5 m/s at the rim), is ten times
    the wheel rate at 2.25 m/s. ``timestep``: the longest MuJoCo step (s). ``caster_radius``
    and ``caster_clearance``: the caster spheres, and the height of the pair away from the
    centre of mass above the floor (m). ``com_height``: height of ``P_c`` above the axle (m).
    ``chassis_thickness``: for the chassis' roll and pitch inertias (m).
    ``contact_timeconst``: MuJoCo's contact time constant (``solref``; s, at least two steps).
    ``noslip_iterations``: passes of MuJoCo's no-slip solver, which removes the creep of its
    soft friction while a contact grips (0: off). ``slip_accel``: the largest reference
    deceleration of a sliding wheel contact (m/s^2; see the module docstring; 0: MuJoCo's).
    """

    no_load_speed: float = 150.0
    timestep: float = 0.001
    caster_radius: float = 0.05
    caster_clearance: float = 0.005
    com_height: float = 0.0
    chassis_thickness: float = 0.2
    contact_timeconst: float = 0.005
    noslip_iterations: int = 3
    slip_accel: float = 5.0

    def __post_init__(self) -> None:
        may_be_zero = ('caster_clearance', 'slip_accel')
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == 'noslip_iterations':
                if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                    raise ValueError(f'noslip_iterations must be an integer >= 0, got {value!r}')
                continue
            if f.name == 'no_load_speed':
                value = float(value)
                if math.isnan(value) or value <= 0.0:
                    raise ValueError(f'no_load_speed must be positive (inf for none), got '
                                     f'{value}')
            else:
                value = check_finite(f.name, value)
                bound = '>= 0' if f.name in may_be_zero else 'positive'
                if f.name != 'com_height' and (value < 0.0 or (value == 0.0
                                                               and f.name not in may_be_zero)):
                    raise ValueError(f'{f.name} must be {bound}, got {value}')
            object.__setattr__(self, f.name, value)
        if self.contact_timeconst < 2.0 * self.timestep:
            raise ValueError(f'contact_timeconst ({self.contact_timeconst} s) must be at least '
                             f'two steps ({2.0 * self.timestep} s)')


def floor_friction(options: PlantOptions, mu: float | None = None) -> float:
    """The floor's friction coefficient: ``mu`` if given, else ``options.mu`` where the plant
    options have one, else 1.0."""
    value = check_finite('mu', mu if mu is not None else getattr(options, 'mu', 1.0))
    if value < 0.0:
        raise ValueError(f'mu must be >= 0, got {value}')
    return value


def motor_torque(command: float, rate: float, stall: float, no_load_speed: float) -> float:
    """The torque a DC motor with a current limit applies for ``command`` at wheel rate ``rate``.

    The supply voltage bounds it to the line through the stall torque ``T_s`` and the no-load
    speed ``w_0``, the current limit to ``+-T_s``:

        max(-T_s, -T_s (1 + rate / w_0))  <=  tau  <=  min(T_s, T_s (1 - rate / w_0))

    (driving, the torque available falls linearly to zero at ``w_0``; braking, up to ``T_s``).
    ``T_s = inf``: no limit; ``w_0 = inf``: the flat limit ``+-T_s``.
    """
    if not math.isfinite(stall):
        return command
    drop = stall * rate / no_load_speed
    upper = stall - drop if drop > 0.0 else stall
    lower = -stall - drop if drop < 0.0 else -stall
    return lower if command < lower else upper if command > upper else command


def static_loads(params: RobotParams, options: PlantOptions | None = None
                 ) -> tuple[float, float]:
    """``(N_wheel, N_casters)``: the static normal load on each driving wheel and on the caster
    pair on the centre-of-mass side (N), from the moment balance about the axle:

        N_casters = g |s_x| / (a/2),   N_wheel = (m g - N_casters) / 2

    (``s_x`` and ``m`` of :func:`~dpf_sim.model.mass_properties`; a payload off the axis of
    symmetry, ``s_y != 0``, shifts load between the sides, which this does not give).
    """
    mp = mass_properties(params, options)
    casters = GRAVITY * abs(mp.s_x) / (0.5 * params.a)
    return 0.5 * (mp.m * GRAVITY - casters), casters


def _f(value: float) -> str:
    return repr(float(value))


def mjcf(params: RobotParams, options: PlantOptions | None = None, mu: float | None = None,
         model_options: MujocoOptions | None = None) -> str:
    """The MJCF text of the platform (see the module docstring)."""
    p, o = params, options or PlantOptions()
    mo = model_options or MujocoOptions()
    r, b, rc = p.r, p.b, mo.caster_radius
    side = 1.0 if mass_properties(p, o).s_x >= 0.0 else -1.0   # the casters that touch
    span = p.a * p.a + 4.0 * b * b
    thick = p.m_c * mo.chassis_thickness ** 2 / 12.0
    i_roll = p.I_c * 4.0 * b * b / span + thick
    i_pitch = p.I_c * p.a * p.a / span + thick
    casters = [(f'caster_{name}', sx * 0.5 * p.a, sy * b,
                rc - r + (0.0 if sx == side else mo.caster_clearance))
               for name, sx, sy in (('front_right', 1.0, -1.0), ('front_left', 1.0, 1.0),
                                    ('rear_right', -1.0, -1.0), ('rear_left', -1.0, 1.0))]
    caster_geoms = ''.join(
        f'\n      <geom name="{n}" type="sphere" size="{_f(rc)}" pos="{_f(x)} {_f(y)} {_f(z)}"/>'
        for n, x, y, z in casters)
    wheels = ''.join(
        f'\n      <body name="{w}_wheel" pos="0 {_f(sy * b)} 0">'
        f'\n        <joint name="{w}_wheel_joint" type="hinge" axis="0 1 0" '
        f'damping="{_f(o.wheel_friction)}" frictionloss="{_f(o.coulomb_friction)}"/>'
        f'\n        <inertial pos="0 0 0" mass="{_f(p.m_w)}" '
        f'diaginertia="{_f(p.I_m)} {_f(p.I_w)} {_f(p.I_m)}"/>'
        f'\n        <geom name="{w}_wheel" type="sphere" size="{_f(r)}"/>'
        f'\n      </body>'
        for w, sy in zip(WHEELS, (-1.0, 1.0), strict=True))
    payload = ''
    if o.has_payload:
        i_p = _f(o.payload_inertia)
        payload = (f'\n      <body name="payload" pos="{_f(o.payload_x)} {_f(o.payload_y)} 0">'
                   f'\n        <inertial pos="0 0 0" mass="{_f(o.payload_mass)}" '
                   f'diaginertia="{i_p} {i_p} {i_p}"/>\n      </body>')
    mu_floor = _f(floor_friction(o, mu))
    solref = f'solref="{_f(mo.contact_timeconst)} 1"'
    pairs = ''.join(
        f'\n    <pair geom1="floor" geom2="{w}_wheel" condim="3" '
        f'friction="{mu_floor} {mu_floor} 0 0 0" {solref} '
        f'solreffriction="-1 {_f(-2.0 / mo.contact_timeconst)}"/>' for w in WHEELS)
    pairs += ''.join(f'\n    <pair geom1="floor" geom2="{n}" condim="1" {solref}/>'
                     for n, *_ in casters)
    motors = ''.join(f'\n    <motor name="{w}_motor" joint="{w}_wheel_joint" gear="1"/>'
                     for w in WHEELS)
    return f"""<mujoco model="labmate">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{_f(mo.timestep)}" gravity="0 0 {_f(-GRAVITY)}" integrator="implicitfast"
          cone="elliptic" noslip_iterations="{mo.noslip_iterations}"/>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1"/>
    <body name="base_link" pos="0 0 {_f(r)}">
      <freejoint name="base"/>
      <inertial pos="{_f(p.d)} 0 {_f(mo.com_height)}" mass="{_f(p.m_c)}"
                diaginertia="{_f(i_roll)} {_f(i_pitch)} {_f(p.I_c)}"/>
      <geom name="chassis" type="box" size="{_f(0.5 * p.a)} {_f(b)} {_f(0.5 * rc)}"
            rgba="0.6 0.6 0.7 0.5"/>{caster_geoms}{wheels}{payload}
    </body>
  </worldbody>
  <contact>{pairs}
  </contact>
  <actuator>{motors}
  </actuator>
</mujoco>
"""


def _rotation(quat: np.ndarray) -> list[float]:
    """The rotation matrix of a quaternion (MuJoCo's ``mju_quat2Mat``), row by row."""
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, quat)
    return out.tolist()


class MujocoEngine:
    """The platform in MuJoCo as an :class:`~dpf_sim.engine.Engine` (see the module docstring).

    ``mu``: the floor's friction coefficient, overriding ``options.mu`` (default: that, or 1.0
    where :class:`~dpf_sim.params.PlantOptions` has no ``mu``). ``substeps``: the fewest MuJoCo
    steps a control period (more where the period is longer than ``model_options.timestep``).
    """

    name = 'mujoco'

    def __init__(self, params: RobotParams, options: PlantOptions | None = None,
                 substeps: int = 1, mu: float | None = None,
                 model_options: MujocoOptions | None = None) -> None:
        if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
            raise ValueError(f'substeps must be an integer >= 1, got {substeps!r}')
        route_warnings()
        self.params = params
        self.substeps = int(substeps)
        self.model_options = model_options or MujocoOptions()
        self._mu = None if mu is None else floor_friction(PlantOptions(), mu)
        options = options or PlantOptions()
        self.delay = CommandDelay(options.command_delay)
        self.applied: tuple[float, float] = (0.0, 0.0)
        self._build(options)
        self.reset(0.0, 0.0, 0.0)

    # --- the model --------------------------------------------------------------------------

    @property
    def mu(self) -> float:
        """The floor's friction coefficient in use."""
        return floor_friction(self.options, self._mu)

    def _build(self, options: PlantOptions) -> None:
        """Compile the model for ``options`` (the state is the model's initial one)."""
        self.options = options
        self.xml = mjcf(self.params, options, self._mu, self.model_options)
        model = mujoco.MjModel.from_xml_string(self.xml)
        data = mujoco.MjData(model)
        self.model, self.data = model, data
        obj = mujoco.mjtObj
        joints = [mujoco.mj_name2id(model, obj.mjOBJ_JOINT, f'{w}_wheel_joint') for w in WHEELS]
        self._wheel_qpos = [int(model.jnt_qposadr[j]) for j in joints]
        self._wheel_dof = [int(model.jnt_dofadr[j]) for j in joints]
        self._pairs = [int(np.flatnonzero(model.pair_geom2 == mujoco.mj_name2id(
            model, obj.mjOBJ_GEOM, f'{w}_wheel'))[0]) for w in WHEELS]
        self._rest: tuple[float, np.ndarray] | None = None     # found by the next reset()
        self._period, self._n = math.nan, 0      # the period of the last step, its MuJoCo steps
        self._warnings = data.warning.number      # a view of MuJoCo's warning counters
        self._unstable = int(self._warnings[_UNSTABLE].sum())

    def _rest_pose(self) -> tuple[float, np.ndarray]:
        """Height and tilt (a quaternion without yaw) of base_link at rest on its contacts:
        0.3 s from the model's initial pose, with the motors off (this resets the state)."""
        if self._rest is None:
            model, data = self.model, self.data
            mujoco.mj_resetData(model, data)
            for _ in range(round(0.3 / model.opt.timestep)):
                mujoco.mj_step(model, data)
            w, x, y, z = data.qpos[3:7].tolist()
            rot = _rotation(data.qpos[3:7])
            half = 0.5 * math.atan2(rot[3], rot[0])     # the tilt alone: q_yaw^-1 q
            cw, sw = math.cos(half), math.sin(half)
            self._rest = (float(data.qpos[2]), np.array(
                [cw * w + sw * z, cw * x + sw * y, cw * y - sw * x, cw * z - sw * w]))
        return self._rest

    def set_options(self, options: PlantOptions) -> None:
        """New plant effects from the next step on: the model is generated and compiled again
        (payload, friction, floor) and the motion carried over (pose and velocities)."""
        if options.command_delay != self.delay.steps:
            self.delay.resize(options.command_delay)
        if self.xml == mjcf(self.params, options, self._mu, self.model_options):
            self.options = options
            return
        qpos, qvel = self.data.qpos.copy(), self.data.qvel.copy()
        self._build(options)
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        mujoco.mj_forward(self.model, self.data)

    # --- the Engine protocol ----------------------------------------------------------------

    def reset(self, x: float, y: float, yaw: float, speed: float = 0.0) -> None:
        rest_z, rest_tilt = self._rest_pose()
        data = self.data
        mujoco.mj_resetData(self.model, data)
        half = 0.5 * yaw
        quat = np.empty(4)
        mujoco.mju_mulQuat(quat, np.array([math.cos(half), 0.0, 0.0, math.sin(half)]),
                           rest_tilt)
        data.qpos[0:3] = (x, y, rest_z)
        data.qpos[3:7] = quat
        data.qvel[0:3] = (speed * math.cos(yaw), speed * math.sin(yaw), 0.0)
        for dof in self._wheel_dof:
            data.qvel[dof] = speed / self.params.r
        mujoco.mj_forward(self.model, data)
        self.applied = (0.0, 0.0)
        self.delay.clear()

    def step(self, tau_r: float, tau_l: float, period: float) -> bool:
        c_r, c_l = self.delay.push((tau_r, tau_l))
        model, data = self.model, self.data
        if period != self._period:
            n = max(self.substeps, math.ceil(period / self.model_options.timestep - 1e-9))
            model.opt.timestep = period / n
            self._period, self._n = period, n
        n = self._n
        saved = data.qpos.copy()
        if not (abs(c_r) <= MAX_TORQUE and abs(c_l) <= MAX_TORQUE):   # NaN, inf, absurd
            return self._diverged(saved, (c_r, c_l))
        stall, w0 = self.options.torque_limit, self.model_options.no_load_speed
        cap = self.model_options.slip_accel
        b0 = 2.0 / self.model_options.contact_timeconst
        ref, (pair_r, pair_l) = model.pair_solreffriction, self._pairs
        r, b = self.params.r, self.params.b
        dof_r, dof_l = self._wheel_dof
        qpos, qvel, ctrl = data.qpos, data.qvel, data.ctrl
        sum_r = sum_l = 0.0
        for _ in range(n):
            u = qvel.tolist()
            if cap:
                # slip velocity of each wheel's contact point: base_link's velocity in the
                # floor plane, turned into the heading, plus w x (0, -+b), less the rim's
                w, x, y, z = qpos[3:7].tolist()
                hx, hy = 1.0 - 2.0 * (y * y + z * z), 2.0 * (w * z + x * y)
                norm = math.hypot(hx, hy)
                v = (hx * u[0] + hy * u[1]) / norm
                v_lat = (hx * u[1] - hy * u[0]) / norm
                s_r = math.hypot(v + b * u[5] - r * u[dof_r], v_lat)
                s_l = math.hypot(v - b * u[5] - r * u[dof_l], v_lat)
                ref[pair_r, 1] = -b0 if s_r * b0 <= cap else -cap / s_r
                ref[pair_l, 1] = -b0 if s_l * b0 <= cap else -cap / s_l
            a_r = motor_torque(c_r, u[dof_r], stall, w0)
            a_l = motor_torque(c_l, u[dof_l], stall, w0)
            ctrl[0], ctrl[1] = a_r, a_l
            mujoco.mj_step(model, data)
            sum_r += a_r
            sum_l += a_l
        self.applied = (sum_r / n, sum_l / n)
        unstable = int(self._warnings[_UNSTABLE].sum())
        if unstable != self._unstable or not (
                all(-DIVERGED < v < DIVERGED for v in qpos.tolist())
                and all(-DIVERGED < v < DIVERGED for v in qvel.tolist())):
            self._unstable = unstable
            return self._diverged(saved, self.applied)
        return True

    def _diverged(self, qpos: np.ndarray, applied: tuple[float, float]) -> bool:
        """Back to the pose ``qpos`` (the last finite one), at rest; ``applied`` as effort."""
        data = self.data
        data.qpos[:] = qpos
        data.qvel[:] = 0.0
        data.qacc_warmstart[:] = 0.0
        mujoco.mj_forward(self.model, data)
        self.applied = applied
        return False

    def observe(self) -> Observation:
        qpos = self.data.qpos
        q, u = qpos.tolist(), self.data.qvel.tolist()
        rot = _rotation(qpos[3:7])
        vx, vy, vz = u[0:3]
        q_r, q_l = self._wheel_qpos
        d_r, d_l = self._wheel_dof
        return Observation(
            x=q[0], y=q[1], yaw=math.atan2(rot[3], rot[0]),     # the heading of base_link's x
            # base_link's velocity in base_link: R^T times the free joint's (world) velocity
            v=rot[0] * vx + rot[3] * vy + rot[6] * vz,
            v_lat=rot[1] * vx + rot[4] * vy + rot[7] * vz,
            w=u[5],                        # the free joint's angular velocity is in base_link
            wheel_position=(q[q_r], q[q_l]), wheel_velocity=(u[d_r], u[d_l]),
            effort=(float(self.applied[0]), float(self.applied[1])))

    def contact_loads(self) -> dict[str, float]:
        """The normal force (N) of each floor contact now, by geom name (wheels, casters)."""
        model, data = self.model, self.data
        force = np.zeros(6)
        out: dict[str, float] = {}
        for i in range(data.ncon):
            contact = data.contact[i]
            mujoco.mj_contactForce(model, data, i, force)
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, contact.geom2)
            out[name] = out.get(name, 0.0) + float(force[0])
        return out
