"""MJCF model of the biped and its ground, and the state mapping to MuJoCo.

Tree (MuJoCo z = our y; the model lives in the x-z plane)::

    world
      ground unit geoms (one plane for a single unit without potholes, else a box
    per unit and per piece between potholes)
      hip            slide x (armature = cage mass if robot.with_cage), slide z; point mass
        thigh_A      hinge hip_A,  axis (0,-1,0): counter-clockwise in the x-z plane = our theta
          shank_A    hinge knee_A, axis (0,-1,0) at the knee: our psi (relative)
            foot_A   sphere of radius FOOT_RADIUS centred on the point foot (+ site)
        thigh_B ... (same)

Joint order = dof order = our q = [x_hip, y_hip, theta_A, psi_A, theta_B,
psi_B], all signs +1, so qpos = q and qvel = qd (``to_mujoco`` /
``from_mujoco`` keep the map explicit). Link inertials are explicit: mass,
CoM at the given distance down the link, diaginertia (I, I, eps): I_yy = our
in-plane inertia, I_xx = I only so MuJoCo's triangle inequality holds (no
out-of-plane motion exists, so it never enters the dynamics).

Ground surfaces sit at z = -FOOT_RADIUS, so a foot sphere's contact distance
equals our -d exactly. Ground geoms have priority 1, so a contact takes their
solref / solimp / friction (``afcjax.mjx.solref`` computes them).

Actuators: ``hip`` is a motor on a fixed tendon (theta_B - theta_A), ``knee_A``
and ``knee_B`` motors on the knees, gear 1, ctrl = our tau (N*m), with
``ctrlrange`` = +-robot.hip_torque_max / knee_torque_max, the limits our gait
controller saturates at (so MuJoCo's clamp never changes a torque we send).

Joint ranges: the hinges carry the robot's angle ranges (hip_angle_min/max for
the thighs, knee_angle_min/max for the knees, rad) with ``limited="false"``. Our
JAX model has no joint stops (the ranges only clip the gait's targets), so the
MJCF must not add them, or the two engines would differ once a knee
hyperextends; a walk whose knee passes its range is not flagged by either.

The ground's solref / solimp are in MuJoCo's direct (negative) format and
depend on the time step dt and on the shanks' ``body_invweight0`` (the
contact-space inverse weight MuJoCo uses as diagApprox; ``afcjax.mjx.solref``):
they reproduce our Kelvin-Voigt ground only at that dt and for these link
masses and lengths. The generated XML says so in a comment with both values.
"""
from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from afcjax.mjx import solref as sr
from afcjax.physics.config import SimConfig
from afcjax.physics.params import RobotParams
from afcjax.physics.terrain import Terrain, is_real

FOOT_RADIUS = 1e-5  # m; contact point offset, see docs/mjx-crosscheck.md
GROUND_EXTENT = 50.0  # m; finite x extent of boxes standing in for infinite units
GROUND_THICKNESS = 0.5  # m; box half-height
EPS_INERTIA = 1e-6  # kg*m^2; out-of-plane inertia that never enters the dynamics
HIP_INERTIA = 1e-6  # kg*m^2; the hip only translates

def matching_config(dt: float = 1e-4) -> SimConfig:
    """Our ``SimConfig`` with MuJoCo's contact-onset rule (``contact_onset="step_start"``: a contact exists
    only in steps that begin in penetration), which the cross-checks need to compare step by step; the
    default ``crossing`` onset differs from MuJoCo in every step where a foot reaches the ground."""
    return SimConfig(dt=dt, contact_onset="step_start")


Q_TO_QPOS = np.arange(6)  # qpos[i] = SIGN[i] * q[Q_TO_QPOS[i]]
SIGN = np.ones(6)
JOINTS = ("x", "y", "hip_A", "knee_A", "hip_B", "knee_B")
BODIES = ("hip", "thigh_A", "shank_A", "thigh_B", "shank_B")


@dataclasses.dataclass(frozen=True)
class ContactOptions:
    """Static contact settings of the generated model.

    condim: 1 (frictionless) or 3 (planar Coulomb friction). cone:
    ``pyramidal`` or ``elliptic`` (MJX has no condim 1 with elliptic).
    form: ``implicit`` (reproduces our implicit-damper step exactly, the
    default) or ``explicit`` (small impedance, damper on the start-of-step
    velocity; model-notes section 8). See ``afcjax.mjx.solref``.
    """

    condim: int = 1
    cone: str = "pyramidal"
    form: str = "implicit"


def ground_segments(terrain: Terrain | None):
    """Ground pieces as (x_lo, x_hi, k, c) with x in m; None = one infinite plane.

    Every unit [unit_start_i, unit_start_{i+1}) is clipped to
    +-GROUND_EXTENT and split by the potholes (x basis only).
    """
    if terrain is None:
        return None
    if terrain.basis != "x":
        raise ValueError("afcjax.mjx builds ground geometry from x positions; terrain.basis must be 'x'")
    starts = np.asarray(terrain.unit_start, dtype=float)
    ks = np.asarray(terrain.unit_stiffness, dtype=float)
    cs = np.asarray(terrain.unit_damping, dtype=float)
    holes = [(lo, hi) for lo, hi in zip(np.asarray(terrain.pothole_start), np.asarray(terrain.pothole_end)) if is_real(lo)]
    segments = []
    for i, (lo, k, c) in enumerate(zip(starts, ks, cs)):
        hi = starts[i + 1] if i + 1 < starts.size else np.inf
        lo = -GROUND_EXTENT if i == 0 else max(lo, -GROUND_EXTENT)  # the first unit also covers x < its start
        hi = min(hi, GROUND_EXTENT)
        pieces = [(lo, hi)]
        for a, b in holes:
            pieces = [p for x0, x1 in pieces for p in ((x0, min(x1, a)), (max(x0, b), x1))]
        segments += [(x0, x1, float(k), float(c)) for x0, x1 in pieces if x1 - x0 > 1e-9]
    return segments


def _f(x) -> str:
    return f"{float(x):.17g}"


def _vec(*xs) -> str:
    return " ".join(_f(x) for x in xs)


def _leg(robot: RobotParams, side: str, condim: int) -> str:
    l1, l2 = float(robot.thigh_length), float(robot.shank_length)
    it, ish = float(robot.thigh_inertia), float(robot.shank_inertia)
    return f"""
      <body name="thigh_{side}">
        <joint name="hip_{side}" type="hinge" axis="0 -1 0" range="{_vec(robot.hip_angle_min, robot.hip_angle_max)}" limited="false"/>
        <inertial pos="0 0 {_f(-float(robot.thigh_com))}" mass="{_f(robot.thigh_mass)}" diaginertia="{_vec(it, it, EPS_INERTIA)}"/>
        <geom name="thigh_{side}" type="capsule" fromto="0 0 0 0 0 {_f(-l1)}" size="0.01" contype="0" conaffinity="0" group="1"/>
        <body name="shank_{side}" pos="0 0 {_f(-l1)}">
          <joint name="knee_{side}" type="hinge" axis="0 -1 0" range="{_vec(robot.knee_angle_min, robot.knee_angle_max)}" limited="false"/>
          <inertial pos="0 0 {_f(-float(robot.shank_com))}" mass="{_f(robot.shank_mass)}" diaginertia="{_vec(ish, ish, EPS_INERTIA)}"/>
          <geom name="shank_{side}" type="capsule" fromto="0 0 0 0 0 {_f(-l2)}" size="0.008" contype="0" conaffinity="0" group="1"/>
          <geom name="foot_{side}" type="sphere" pos="0 0 {_f(-l2)}" size="{_f(FOOT_RADIUS)}" contype="1" conaffinity="0" condim="{condim}" priority="0"/>
          <site name="foot_{side}" pos="0 0 {_f(-l2)}"/>
        </body>
      </body>"""


def _ground(segments, params, friction: float, condim: int) -> str:
    z = -FOOT_RADIUS
    common = f'contype="0" conaffinity="1" condim="{condim}" priority="1" friction="{_f(friction)} 0 0"'
    if segments is None or (len(segments) == 1 and segments[0][0] <= -GROUND_EXTENT and segments[0][1] >= GROUND_EXTENT):
        ref, imp = params[0]
        return f'    <geom name="ground_0" type="plane" size="0 0 1" pos="0 0 {_f(z)}" {common} solref="{_vec(*ref)}" solimp="{_vec(*imp)}"/>'
    rows = []
    for i, ((x0, x1, _, _), (ref, imp)) in enumerate(zip(segments, params)):
        rows.append(
            f'    <geom name="ground_{i}" type="box" size="{_vec((x1 - x0) / 2, 1.0, GROUND_THICKNESS)}" '
            f'pos="{_vec((x0 + x1) / 2, 0.0, z - GROUND_THICKNESS)}" {common} solref="{_vec(*ref)}" solimp="{_vec(*imp)}"/>'
        )
    return "\n".join(rows)


def mjcf_xml(robot: RobotParams, ground_params, segments=None, *, dt: float = 1e-4, options: ContactOptions = ContactOptions(),
             friction: float = 0.8, impratio: float = 1.0, invweight: float | None = None) -> str:
    """MJCF text. ``ground_params``: per ground geom ((solref 2,), (solimp 5,)); ``segments`` as ``ground_segments``;
    ``invweight``: the shanks' body_invweight0 (1/kg) the solref was computed with, for the file's comment."""
    armature = float(robot.cage_mass) if robot.with_cage else 0.0
    hip_tau, knee_tau = float(robot.hip_torque_max), float(robot.knee_torque_max)
    weight = "" if invweight is None else f" and the shanks' body_invweight0 = {_f(invweight)} 1/kg"
    return f"""<mujoco model="uabot">
  <!-- afcjax.mjx.mjcf: the ground's solref/solimp (direct format, {options.form} damper) were computed by
       afcjax.mjx.solref for timestep = {_f(dt)} s{weight}; they reproduce the Kelvin-Voigt
       ground only at that timestep and for these link masses. Joint ranges are the robot's angle ranges,
       not stops (limited="false", as in afcjax); ctrlrange is the torque limit afcjax saturates at. -->
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{_f(dt)}" gravity="0 0 {_f(-float(robot.gravity))}" integrator="Euler" cone="{options.cone}"
          impratio="{_f(impratio)}" solver="Newton" iterations="100" ls_iterations="50" tolerance="1e-15" jacobian="dense"/>
  <worldbody>
{_ground(segments, ground_params, friction, options.condim)}
    <body name="hip">
      <joint name="x" type="slide" axis="1 0 0" armature="{_f(armature)}"/>
      <joint name="y" type="slide" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="{_f(robot.hip_mass)}" diaginertia="{_vec(HIP_INERTIA, HIP_INERTIA, HIP_INERTIA)}"/>
      <geom name="hip" type="sphere" size="0.03" contype="0" conaffinity="0" group="1"/>
      <site name="hip"/>{_leg(robot, "A", options.condim)}{_leg(robot, "B", options.condim)}
    </body>
  </worldbody>
  <tendon>
    <fixed name="hip"><joint joint="hip_A" coef="-1"/><joint joint="hip_B" coef="1"/></fixed>
  </tendon>
  <actuator>
    <motor name="hip" tendon="hip" gear="1" ctrllimited="true" ctrlrange="{_vec(-hip_tau, hip_tau)}"/>
    <motor name="knee_A" joint="knee_A" gear="1" ctrllimited="true" ctrlrange="{_vec(-knee_tau, knee_tau)}"/>
    <motor name="knee_B" joint="knee_B" gear="1" ctrllimited="true" ctrlrange="{_vec(-knee_tau, knee_tau)}"/>
  </actuator>
</mujoco>
"""


@dataclasses.dataclass(frozen=True)
class Built:
    """A compiled model and how it was made.

    model: mujoco.MjModel; xml: its MJCF text (self-contained, loads to the
    same model); invweight: contact-space inverse weight Ahat = body_invweight0
    of a shank (1/kg) used in the solref scaling; ground_geoms: geom ids of the
    ground pieces (order of ``segments``); segments: ``ground_segments`` output.
    """

    model: object
    xml: str
    invweight: float
    ground_geoms: tuple
    segments: object


def build(robot: RobotParams, terrain: Terrain | None = None, *, dt: float = 1e-4, options: ContactOptions = ContactOptions(),
          stiffness: float = 3e4, damping: float = 200.0) -> Built:
    """Compile the biped on ``terrain`` (or on one plane of ``stiffness`` N/m, ``damping`` N*s/m).

    Two passes: compile to read the shanks' body_invweight0, then write the
    mass-normalised solref / solimp (``afcjax.mjx.solref``) into the MJCF and
    compile again. With friction (condim 3, elliptic) impratio is set so the
    stick phase reproduces the terrain's tangential damping on its first unit.
    """
    segments = ground_segments(terrain)
    units = [(stiffness, damping)] if segments is None else [(k, c) for _, _, k, c in segments]
    friction = float(terrain.friction) if terrain is not None else 0.8
    c_t = float(terrain.tangential_damping) if terrain is not None else 2.0e4
    placeholder = [((0.02, 1.0), (0.9, 0.95, 0.001, 0.5, 2.0))] * len(units)
    probe = mujoco.MjModel.from_xml_string(mjcf_xml(robot, placeholder, segments, dt=dt, options=options))
    shanks = [mujoco.mj_name2id(probe, mujoco.mjtObj.mjOBJ_BODY, f"shank_{s}") for s in "AB"]
    w = probe.body_invweight0[shanks, 0]
    if not np.isclose(w[0], w[1], rtol=1e-12):
        raise ValueError(f"shank inverse weights differ ({w}); one ground solref cannot match both feet")
    invweight = float(w[0])
    params = [sr.contact_params(k, c, invweight, dt, options.form) for k, c in units]
    impratio = sr.impratio(units[0][1], c_t) if options.condim > 1 and options.cone == "elliptic" else 1.0
    xml = mjcf_xml(robot, params, segments, dt=dt, options=options, friction=friction, impratio=impratio,
                   invweight=invweight)
    model = mujoco.MjModel.from_xml_string(xml)
    ground = tuple(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"ground_{i}") for i in range(len(units)))
    return Built(model=model, xml=xml, invweight=invweight, ground_geoms=ground, segments=segments)


def to_mujoco(q, qd):
    """(qpos (6,), qvel (6,)) of our (q, qd); numpy float64."""
    q, qd = np.asarray(q, np.float64), np.asarray(qd, np.float64)
    return SIGN * q[Q_TO_QPOS], SIGN * qd[Q_TO_QPOS]


def from_mujoco(qpos, qvel):
    """(q (6,), qd (6,)) of MuJoCo's (qpos, qvel); numpy float64."""
    q, qd = np.empty(6), np.empty(6)
    q[Q_TO_QPOS] = SIGN * np.asarray(qpos, np.float64)
    qd[Q_TO_QPOS] = SIGN * np.asarray(qvel, np.float64)
    return q, qd
