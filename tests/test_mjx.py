"""MuJoCo / MJX cross-check (quick size) and the pieces it is built from.

mujoco is the optional extra ``afcjax[mjx]``; CI installs it, so these run there.
"""
import subprocess
import sys

import pytest

pytest.importorskip("mujoco")
pytest.importorskip("mujoco.mjx")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import afcjax  # noqa: E402
from afcjax.mjx import checks, drop, mjcf, report, solref  # noqa: E402

KEYS = {"check", "quantity", "error", "tolerance", "passed", "detail"}
# The tolerances the docs state; a change here must be a change in docs/mjx-crosscheck.md too.
STATED = {
    "multibody": 1e-9,
    "multibody-mjx": 1e-9,
    "contact-law": 1e-6,
    "drop": 1e-6,
    "walk": 5e-3,
}


@pytest.fixture(scope="module")
def rows():
    return checks.run_checks(quick=True)


def test_quick_checks_pass(rows):
    failed = [r for r in rows if not r["passed"]]
    assert not failed, report.format_table(failed)


# The rows of the full `afcjax mjx-check` (29); the quick size must give every one of them (issue 37 item 5:
# the full check failed on a row the quick one never ran).
WALK_ROWS = [("walk", "CoM error, max over the first cycle, m"), ("walk", "foot error, max over the first cycle, m"),
             ("walk", "time before CoM error > 1 cm, s (must be >= first cycle)")]
FULL_ROWS = [
    ("multibody", "mass matrix vs mj_fullM, max|dM|/max|M|"),
    ("multibody", "mass matrix, float64-array robot leaves, max|dM|/max|M|"),
    ("multibody", "bias forces vs qfrc_bias, max|dh|/max|h|"),
    ("multibody", "feet (sites) and CoM (subtree_com), m"),
    ("multibody", "actuation B tau vs qfrc_actuator, N*m"),
    ("multibody-mjx", "mass matrix vs mjx.full_m, max|dM|/max|M|"),
    ("multibody-mjx", "bias forces vs qfrc_bias, max|dh|/max|h|"),
    ("contact-law", "normal force, MuJoCo vs our step (relative)"),
    ("contact-law", "MuJoCo force vs k d + c d_dot(end of step) (relative)"),
    ("contact-law", "MuJoCo force vs k d + c d_dot(start of step) (relative)"),
    ("contact-law", "elliptic stick: MuJoCo f_t vs -c_t v_t(end of step) (relative)"),
    ("drop", "peak normal force (relative)"),
    ("drop", "peak penetration (relative)"),
    ("drop", "rebound: max CoM up-velocity after contact (rel. to impact speed)"),
    ("drop", "penetration at the end (relative)"),
    ("drop", "settle time (5 % band), s"),
    ("drop", "force series, MuJoCo C vs MJX, max|dF|/peak"),
] + WALK_ROWS * len(checks.WALK_GROUNDS_FULL)


def test_the_quick_size_gives_every_row_of_the_full_check(rows):
    assert [(r["check"], r["quantity"]) for r in rows] == FULL_ROWS


def test_random_torques_stay_within_the_mjcf_ctrlrange():
    """Issue 37 item 5: torques ~ N(0, 10) reached 37.7 N*m, which MuJoCo clips to the +-30 ctrlrange and
    ours does not: the full check's actuation row failed. Every torque the checks send is within it."""
    rng = np.random.default_rng(0)
    for robot in checks._robots(seed=0) + [afcjax.uabot(hip_torque_max=12.0, knee_torque_max=8.0)]:
        lo, hi = mjcf.build(robot).model.actuator_ctrlrange.T
        _, _, tau = checks.random_states(rng, 2000, robot)
        assert np.all((tau >= lo) & (tau <= hi)) and np.abs(tau).max() == pytest.approx(hi.max())


def test_rows_have_the_stated_shape_and_tolerances(rows):
    assert {r["check"] for r in rows} == set(STATED)
    constants = {checks.TOL_MULTIBODY, checks.TOL_KINEMATICS, checks.TOL_CONTACT, checks.TOL_EXPLICIT,
                 checks.TOL_SETTLE, checks.TOL_WALK_COM, checks.TOL_WALK_FOOT}
    for r in rows:
        assert set(r) == KEYS
        assert isinstance(r["error"], float) and isinstance(r["passed"], bool)
        if "must be >=" in r["quantity"]:  # a time before divergence is held to its ground's first cycle
            ground = r["detail"].split(";")[0]
            assert any(x["detail"].startswith(f"{ground}; first cycle {r['tolerance']:.4g} s") for x in rows), r
            continue
        assert r["tolerance"] in constants, r
        if r["quantity"].startswith(("mass matrix", "bias forces")):
            assert r["tolerance"] == STATED[r["check"]] == 1e-9
        if r["check"] == "drop" and "peak" in r["quantity"]:
            assert r["tolerance"] == STATED["drop"]
        if r["check"] == "walk":
            assert r["tolerance"] == STATED["walk"]


def test_contact_equivalence_is_exact(rows):
    """The solref mapping is exact: rounding-level agreement, far inside the 1 % the issue asks for."""
    for r in rows:
        if r["check"] in ("contact-law", "drop") and "start of step" not in r["quantity"] and "settle" not in r["quantity"]:
            assert r["error"] < 1e-9, r


def test_format_table_and_json(rows):
    table = report.format_table(rows)
    assert table.splitlines()[-1].startswith(f"{len(rows)}/{len(rows)} passed")
    import json

    back = json.loads(report.format_json(rows + [report.row("x", "y", float("inf"), 1.0)]))
    assert back[-1]["error"] == "inf" and back[-1]["passed"] is False


def test_state_mapping_roundtrip():
    rng = np.random.default_rng(0)
    q, qd = rng.normal(size=6), rng.normal(size=6)
    qpos, qvel = mjcf.to_mujoco(q, qd)
    q2, qd2 = mjcf.from_mujoco(qpos, qvel)
    np.testing.assert_array_equal(q, q2)
    np.testing.assert_array_equal(qd, qd2)
    m = mjcf.build(afcjax.uabot()).model
    assert [m.joint(i).name for i in range(m.njnt)] == list(mjcf.JOINTS)


def test_xml_is_self_contained():
    """The written MJCF reloads to the same model, with the cage as armature on x only."""
    robot = afcjax.uabot(with_cage=True)
    built = mjcf.build(robot, stiffness=24e4, damping=0.32e4)
    again = mujoco.MjModel.from_xml_string(built.xml)
    np.testing.assert_array_equal(again.geom_solref, built.model.geom_solref)
    np.testing.assert_array_equal(again.geom_solimp, built.model.geom_solimp)
    np.testing.assert_array_equal(again.dof_armature, [robot.cage_mass, 0, 0, 0, 0, 0])


def test_mjcf_declares_torque_limits_joint_ranges_and_what_its_solref_depends_on():
    """Issue 13 item 15: ctrlrange = the torque limits our gait saturates at; the joints carry the robot's angle
    ranges without stops (our model has none, so MuJoCo must not add them); the XML says that its solref holds
    only for its timestep and the shanks' body_invweight0."""
    robot = afcjax.uabot()
    built = mjcf.build(robot, dt=1e-4, stiffness=24e4, damping=0.32e4)
    m = built.model
    np.testing.assert_array_equal(m.actuator_ctrllimited, [1, 1, 1])
    np.testing.assert_allclose(m.actuator_ctrlrange, [[-30, 30]] * 3)
    knees = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"knee_{s}") for s in "AB"]
    hips = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"hip_{s}") for s in "AB"]
    np.testing.assert_allclose(m.jnt_range[knees], [[float(robot.knee_angle_min), float(robot.knee_angle_max)]] * 2)
    np.testing.assert_allclose(m.jnt_range[hips], [[float(robot.hip_angle_min), float(robot.hip_angle_max)]] * 2)
    assert not m.jnt_limited.any()
    assert "timestep = 0.0001 s" in built.xml and f"body_invweight0 = {mjcf._f(built.invweight)} 1/kg" in built.xml


def test_solref_gives_our_regulariser():
    """In the engine: R = 1/(dt c), B = 1/dt, K*imp = k/(dt c) for each contact row."""
    robot = afcjax.uabot()
    k, c, dt = 12e4, 1.28e4, 1e-4
    built = mjcf.build(robot, dt=dt, stiffness=k, damping=c)
    m, d = built.model, mujoco.MjData(built.model)
    q, _ = drop.drop_state(robot)
    q[1] -= drop.DROP_HEIGHT + 1e-3
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    assert d.nefc == 2
    np.testing.assert_allclose(d.efc_R[:2], 1.0 / (dt * c), rtol=1e-12)
    np.testing.assert_allclose(d.efc_KBIP[:2, 1], 1.0 / dt, rtol=1e-12)
    np.testing.assert_allclose(d.efc_KBIP[:2, 0] * d.efc_KBIP[:2, 2], k / (dt * c), rtol=1e-12)
    ref, imp = solref.contact_params([k, 2 * k], [c, 2 * c], built.invweight, dt)
    assert ref.shape == (2, 2) and imp.shape == (2, 5)


def test_ground_units_and_potholes_become_boxes():
    t = afcjax.ground(unit_start=[-1.0, 0.5], stiffness=[3e4, 48e4], damping=[200.0, 5.12e4], potholes=[(1.0, 0.2)])
    segs = mjcf.ground_segments(t)
    assert [(round(a, 9), round(b, 9)) for a, b, _, _ in segs] == [(-50.0, 0.5), (0.5, 1.0), (1.2, 50.0)]
    built = mjcf.build(afcjax.uabot(), t)
    solrefs = built.model.geom_solref[list(built.ground_geoms)]
    assert solrefs[1, 0] == solrefs[2, 0] != solrefs[0, 0]


def test_import_afcjax_does_not_import_mujoco():
    code = "import sys; sys.modules['mujoco'] = None; import afcjax; print('ok')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr


def test_bench_runs():
    from afcjax.mjx import mjx_steps_per_second

    assert mjx_steps_per_second(batch=2, n_steps=5) > 0


def test_plain_mujoco_bench_runs_and_stands():
    """The plain-MuJoCo (C, rollout) baseline of benchmarks/throughput.py: it runs on threads and the robot
    stands for the whole rollout (it raises if a world falls or diverges)."""
    from afcjax.mjx.bench import mujoco_steps_per_second

    assert mujoco_steps_per_second(batch=3, n_steps=2000, threads=2) > 0


def _preset_walk(cycles: int):
    """A Table 5+6+7 walk (footstep-basis units, potholes) with the AFC and both strategies, sampled every 10 ms."""
    from afcjax.control.presets import strategy_preset
    from afcjax.paper import scenario

    terrain = scenario.preset("table5-6-7", placement=scenario.Placement(anchor=scenario.anchor_for(1.0))).terrain
    policy, strategy = strategy_preset("robust", 0.45, step_length_control=1.0, velocity_control=1.0)
    params = afcjax.WalkParams(afcjax.RobotParams(), terrain, afcjax.GaitParams(), strategy)
    result = afcjax.simulate(params, policy, max_cycles=cycles, max_time=0.5 * cycles + 2,
                             trajectory_every=100)
    return params, result


def test_exported_walk_keys_are_its_states_and_footholds_stand_on_their_units():
    """export-mjcf (issue 17): every key is the walk's sample (the feet where our kinematics put them), and
    on the footstep-basis Table 5 units each foothold of the walk lies on the unit it stood on in the walk."""
    from afcjax.mjx import export
    from afcjax.physics import kinematics as kin
    from afcjax.sim.records import trajectory_until_end

    params, result = _preset_walk(cycles=12)
    assert int(result.cycles) == 12
    xml, n_keys = export.walk_mjcf(params, result, dt=1e-4, sample_every=3)
    model = mujoco.MjModel.from_xml_string(xml)
    t, q, qd = trajectory_until_end(result)
    kept = np.unique(np.append(np.arange(0, len(t), 3), len(t) - 1))
    assert model.nkey == n_keys == kept.size
    data = mujoco.MjData(model)
    for key, i in enumerate(kept):
        mujoco.mj_resetDataKeyframe(model, data, key)
        mujoco.mj_kinematics(model, data)
        assert data.time == pytest.approx(float(t[i]), abs=1e-7)
        np.testing.assert_allclose(data.qvel, mjcf.to_mujoco(q[i], qd[i])[1], rtol=1e-6, atol=1e-7)
        feet = np.asarray(kin.foot_positions(params.robot, q[i]))
        for leg, side in enumerate("AB"):
            site = data.site(f"foot_{side}").xpos
            np.testing.assert_allclose([site[0], site[2]], feet[leg], atol=2e-6)
    steps = np.asarray(params.terrain.unit_start)
    x_terrain = export.as_x_basis(params.terrain, export.footholds(result), float(params.gait.step_length))
    starts_x = np.asarray(x_terrain.unit_start)
    for j, x in enumerate(export.footholds(result)):
        assert np.searchsorted(steps, j, side="right") == np.searchsorted(starts_x, x, side="right"), j
    assert len(set(np.searchsorted(steps, np.arange(13), side="right"))) > 1  # the walk crosses unit boundaries


def test_export_mjcf_command_writes_a_model_that_loads(tmp_path, capsys):
    from afcjax.cli import main

    out = tmp_path / "walk.xml"
    assert main(["export-mjcf", "--pothole", "0.2@3", "--cycles", "3", "--out", str(out), "--key-every", "0.2"]) == 0
    model = mujoco.MjModel.from_xml_path(str(out))
    printed = capsys.readouterr().out
    assert f"{model.nkey} keyframes, one per 0.2 s" in printed and "python -m mujoco.viewer --mjcf=" in printed
    assert model.nkey >= 6 and model.key(0).name == "t=0.010 s, cycle 1"
    for argv, message in ((["--key-every", "0.015"], "--key-every must be a multiple of 0.01 s"),
                          (["--key-every", "0"], "--key-every must be a multiple"),
                          (["--out", str(tmp_path / "walk.txt")], "--out must name a .xml file")):
        args = ["export-mjcf", "--cycles", "3", "--out", str(out), *argv]
        assert main(args) == 2
        assert message in capsys.readouterr().err
