"""Bad input is rejected at the boundary with the field and its valid range; the CLI exits 2."""
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

import afcjax
from afcjax.cli import main
from afcjax.validation import check_writable


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: afcjax.flat_ground(-1.0, 100.0), "terrain.unit_stiffness"),
        (lambda: afcjax.flat_ground(48e4, float("nan")), "terrain.unit_damping"),
        (lambda: afcjax.flat_ground(48e4, 100.0, friction=-0.1), "terrain.friction"),
        (lambda: afcjax.uabot(thigh_mass=0.0), "robot.thigh_mass"),
        (lambda: afcjax.GaitParams(step_length=0.18, final_com_x=0.3).validate(), "gait.final_com_x"),
        (lambda: afcjax.GaitParams(step_length=0.6, final_com_x=0.3).validate(afcjax.RobotParams()), "gait.step_length"),
        (lambda: afcjax.SimConfig(contact_model="rigid"), "config.contact_model"),
        (lambda: afcjax.SimConfig(contact_onset="late"), "config.contact_onset"),
        (lambda: afcjax.SimConfig(dt=-1e-4), "config.dt"),
        (lambda: afcjax.ground([0.0], [1e5], [10.0], potholes=[(1.0, 0.3), (1.2, 0.3)]), "overlap"),
        (lambda: afcjax.ground([0.0, 1.0], [1e5], [10.0]), "unit_start, stiffness and damping"),
        # issue 13 items 5 and 6: non-finite positions and mismatched shapes
        (lambda: afcjax.ground([0.0], [1e5], [10.0], potholes=[(float("nan"), 0.2)]).validate(), "terrain.pothole_start"),
        (lambda: afcjax.flat_ground(48e4, 100.0).replace(unit_start=np.array([np.inf])).validate(), "terrain.unit_start"),
        (lambda: afcjax.flat_ground(48e4, 100.0).replace(unit_stiffness=np.array([1e5, 2e5])).validate(),
         "terrain.unit_start, terrain.unit_stiffness, terrain.unit_damping must have one shape"),
    ],
)
def test_bad_parameters_name_the_field(make, field):
    with pytest.raises(afcjax.ParameterError, match=field.replace(".", r"\.")) as info:
        make()
    message = str(info.value)
    assert any(word in message for word in ("must", "one of", "overlap", "valid range"))


def test_message_gives_the_valid_range():
    with pytest.raises(afcjax.ParameterError) as info:
        afcjax.flat_ground(-5.0, 100.0)
    assert "(0, 1e+09] N/m" in str(info.value) and "got -5" in str(info.value)


def test_unknown_parameter_is_rejected():
    with pytest.raises(afcjax.ParameterError, match="unknown robot parameter"):
        afcjax.uabot(thigh_lenght=0.3)


def test_batched_validation_names_the_bad_element():
    good = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 100.0), afcjax.GaitParams())
    batch = afcjax.broadcast(good, 3)
    batch = batch.replace(terrain=batch.terrain.replace(unit_stiffness=np.array([[1e5], [-2.0], [1e5]])))
    with pytest.raises(afcjax.ParameterError, match=r"\[1,0\]=-2"):
        afcjax.simulate_batch(batch, max_cycles=1, max_time=0.01)


@pytest.mark.parametrize(
    "argv",
    [
        ["walk", "--stiffness", "-1"],
        ["walk", "--damping", "nan"],
        ["walk", "--step-length", "0.6"],
        ["walk", "--contact-model", "rigid"],
        ["walk", "--pothole", "1.0"],
        ["walk", "--no-such-option"],
        ["walk", "--cycles", "0"],
        ["walk", "--pothole", "0.2@1"],  # the first two steps start the walk
        ["walk", "--pothole", "0.2@6", "--pothole", "0.2@7"],  # overlapping
        ["walk", "--pothole", "0.40@6"],  # wider than the legs reach
        ["walk", "--pothole", "0.2@6", "--pothole", "2.0:0.2"],  # two forms mixed
        ["walk", "--strategy", "both", "--controller", "afc"],  # no potholes by step
        ["walk", "--strategy", "velocity", "--pothole", "0.2@6"],  # eq. 6 needs the AFC
        ["walk", "--terrain", "table5-6-7", "--pothole", "0.2@6"],
        ["walk", "--terrain", "table9"],
        ["walk", "--pothole", "nan:0.2"],  # issue 13 item 5: walked as if there were no pothole
        ["walk", "--pothole", "inf:0.2"],
        ["walk", "--dt", "1e-2"],  # issue 37 item 6: walked, then `stall` in cycle 1-2 from the integrator
        ["walk", "--dt", "1.5e-3"],  # beyond the ground spring's stable step on the default ground
        ["walk", "-k", "1e-3"],  # issue 37 item 6: walked, then `foot_in_pothole` on ground with no pothole
        ["walk", "--stiffnes", "1e5"],  # issue 13 item 11: abbreviations are not accepted
        ["walk", "--animate", "walk.png"],  # an animation is a .gif or .mp4
        ["--cpu-devices", "0", "walk"],
    ],
)
def test_cli_bad_input_exits_2_and_writes_nothing(argv, tmp_path, capsys):
    plot = tmp_path / "walk.png"
    with pytest.raises(SystemExit) as info:
        sys.exit(main(argv + ["--plot", str(plot)]))
    assert info.value.code == 2
    assert not plot.exists() and list(tmp_path.iterdir()) == []
    out = capsys.readouterr()
    assert out.out == ""
    assert "error" in out.err


@pytest.mark.parametrize("argv, message", [
    # issue 37 item 9: the message was about a --max-time never given
    (["--cycles", "7197"], "--cycles 7197 implies a simulated time limit of 0.5 s per cycle + 2 s = 3600.5 s, above "
                           "the 3600 s a walk may take: --cycles must be in [1, 7196]"),
    (["--cycles", "100", "--max-time", "4000"], "--max-time must be in (0, 3600] s; got 4000"),
    # issue 37 item 6: potholes the walk cannot cross or never reaches were walked
    (["--pothole", "1.0:5"], "--pothole 1:5: no step can cross a pothole 5 m wide: the legs reach at most 0.362 m; "
                             "the width must be in (0, 0.362) m"),
    (["--pothole", "50:0.2"], "--cycles 30 nominal steps of 0.18 m end at x = 5.4 m; the start must be in (0, 5.4) m"),
    (["--pothole=-0.3:0.2"], "the walk starts with its feet at x = -0.18 and 0 m"),
    (["--controller", "afc", "--u-fd", "0.3", "--cycles", "20", "--pothole", "2.0:0.2"],
     "--cycles 20 nominal steps of 0.09 m end at x = 1.8 m"),
    (["--pothole", "0.2@6", "--cycles", "5"], "--pothole 0.2@6: span step 6 is never walked: --cycles 5 walks steps "
                                              "1-5; the span step must be in [2, 5]"),
    # issue 37 item 8: an empty --plot / --animate walked and wrote nothing
    (["--plot", ""], "--plot must name a .png file; got ''"),
    (["--animate", ""], "--animate must name a .gif or .mp4 file; got ''"),
])
def test_cli_walk_refuses_what_it_cannot_walk_and_says_what_to_change(argv, message, capsys):
    assert main(["walk"] + argv) == 2
    assert message in capsys.readouterr().err


def test_cli_walk_json_plot_and_animation(tmp_path):
    from PIL import Image

    plot, movie = tmp_path / "walk.png", tmp_path / "walk.gif"
    proc = subprocess.run(
        [sys.executable, "-m", "afcjax.cli", "walk", "--cycles", "3", "--json", "--plot", str(plot), "--animate", str(movie)],
        capture_output=True, text=True, check=True,
    )
    data = json.loads(proc.stdout)
    assert data["summary"]["status"] == "completed" and len(data["cycles"]) == 3
    assert data["summary"]["fall_cycle"] is None and data["summary"]["message"] == afcjax.status.message(1)
    assert {"u_f", "x_f", "step_length"} <= set(data["cycles"][0]) and "status" not in data["cycles"][0]
    assert set(data["units"]) == set(data["cycles"][0]) and data["units"]["u_f"] == "m/s"
    assert data["cycles"][0]["u_fd"] is None  # the fixed gait has no desired speed
    assert plot.stat().st_size > 10_000
    # real time at 25 frames/s from samples every 0.01 s: one frame per 0.04 s of the walk, and no frame
    # after its end
    frames = Image.open(movie).n_frames
    assert frames == int(data["summary"]["time_s"] / 0.04) + 1, (frames, data["summary"]["time_s"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walk.gif", "walk.png"]  # no temporary files left


def test_cli_help_lists_commands():
    proc = subprocess.run([sys.executable, "-m", "afcjax.cli", "--help"], capture_output=True, text=True, check=True)
    assert "walk" in proc.stdout


@pytest.mark.parametrize("settings, field", [
    (dict(max_cycles=0), "max_cycles"), (dict(max_cycles=2.5), "max_cycles"), (dict(max_cycles=True), "max_cycles"),
    (dict(max_time=0.0), "max_time"), (dict(max_time=float("nan")), "max_time"),
    (dict(trajectory_every=-1), "trajectory_every"),
])
def test_run_settings_are_checked_in_the_python_api(settings, field):
    """Issue 13 item 11: max_cycles / max_time / trajectory_every are rejected before compiling, field named."""
    params = afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(48e4, 100.0), afcjax.GaitParams())
    with pytest.raises(afcjax.ParameterError, match=field):
        afcjax.simulate(params, **settings)


def test_machine_readable_output_is_clean_whatever_a_dependency_prints():
    """Issue 13 item 14: MJX's import printed "Failed to import warp" on stdout before mjx-check's JSON. Inside
    ``stdout_to_stderr`` Python prints and C writes to file descriptor 1 both go to stderr."""
    code = ("import os, sys\nfrom afcjax.cli import stdout_to_stderr\nwith stdout_to_stderr():\n"
            "    print('python noise')\n    os.write(1, b'c noise\\n')\nprint('{\"clean\": 1}')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == {"clean": 1}
    assert "python noise" in out.stderr and "c noise" in out.stderr


@pytest.mark.parametrize("argv", [
    ["walk", "--cycles", "2", "--plot", "{tmp}/missing/walk.png"],
    ["reproduce", "fig5", "--out", "{tmp}/a-file/out"],
    ["map", "{tmp}", "--x", "width", "--y", "k", "--out", "{tmp}/missing/map.png"],
])
def test_outputs_are_checked_writable_before_any_work(argv, tmp_path, capsys):
    """Issue 13 item 10: a plot or map into a folder that cannot take it was a traceback after the walk."""
    (tmp_path / "a-file").write_text("not a folder")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "error" in err and ("does not exist" in err or "not a folder" in err or "not writable" in err)


def test_a_batch_is_checked_walk_by_walk_against_its_own_bounds():
    """Issue 14: a bound that is another field was reduced to its minimum over the batch, so a valid batch
    (x_fc 0.25 < L_S 0.3 in walk 0, 0.1 < 0.2 in walk 1) was rejected; now each walk meets its own bound and
    the message names the field of the bound and the offending walk."""
    ok = afcjax.stack([afcjax.GaitParams(step_length=0.3, final_com_x=0.25), afcjax.GaitParams(step_length=0.2, final_com_x=0.1)])
    ok.validate()
    bad = afcjax.stack([afcjax.GaitParams(step_length=0.3, final_com_x=0.25), afcjax.GaitParams(step_length=0.2, final_com_x=0.21)])
    with pytest.raises(afcjax.ParameterError, match=r"gait.final_com_x must be in \(0, gait.step_length\) m; got \[1\]=0.21"):
        bad.validate()


def test_simulate_throw_raises_with_the_status_message(nominal_params):
    """Issue 14: status codes carry a message; ``throw=True`` raises it (a walk into a wide pothole falls)."""
    params = nominal_params.replace(terrain=afcjax.ground([-1e9], [48e4], [100.0], potholes=[(0.2, 0.5)]))
    result = afcjax.simulate(params, max_cycles=4)
    assert int(result.status) == afcjax.status.FOOT_IN_POTHOLE
    with pytest.raises(afcjax.WalkFailure, match="foot_in_pothole in cycle .*fell into a pothole"):
        afcjax.simulate(params, max_cycles=4, throw=True)
    assert all(afcjax.status.message(code) for code in afcjax.status.NAMES)


def test_readme_and_help_give_every_status_its_one_meaning():
    """Issue 17: the README's status table and ``--help`` say what each status means, from one source."""
    readme = open(os.path.join(os.path.dirname(__file__), "..", "README.md")).read()
    for code, name in afcjax.status.NAMES.items():
        if code != afcjax.status.RUNNING:
            assert f"| `{name}` | {afcjax.status.MESSAGES[code]} |" in readme
            assert afcjax.status.MESSAGES[code] in afcjax.status.help_text()


def test_status_caption_explains_the_statuses_a_figure_shows():
    """Issue 17: every figure with a fall says what its statuses mean (and the 1-based cycle count)."""
    from afcjax.io import plotting
    from afcjax.sim import status as st

    plt = plotting.pyplot()
    fig = plt.figure()
    plotting.add_status_caption(fig, ["completed", "stall", "foot_in_pothole", "stall"])
    (text,) = [t.get_text().replace("\n", " ") for t in fig.texts]
    assert text.startswith("cycles counted from 1")
    assert f"stall: {st.MESSAGES[st.STALL]}" in text and f"foot_in_pothole: {st.MESSAGES[st.FOOT_IN_POTHOLE]}" in text
    assert "completed:" not in text and text.count("stall:") == 1
    empty = plt.figure()
    plotting.add_status_caption(empty, ["completed"])
    assert not empty.texts
    plt.close("all")
    assert st.code_of("hip_collapse") == st.HIP_COLLAPSE
    with pytest.raises(ValueError, match="unknown status name 'fell'"):
        st.code_of("fell")


# --- issue 37 items 6 and 7: integrator limits, a ground that cannot carry the robot, leaf shapes ----------------


def _walk(k=48e4, c=100.0, **terrain):
    return afcjax.WalkParams(afcjax.RobotParams(), afcjax.flat_ground(k, c, **terrain), afcjax.GaitParams())


def test_time_steps_beyond_where_the_integrator_is_trusted_are_refused():
    """--dt 1e-2 and 5e-3 walked and reported `stall` in cycle 1-2: the integrator's failure, not the robot's.
    Refused: dt above config.DT_MAX, and dt beyond the explicit ground spring's stable step on the walk's ground
    (afcjax.physics.limits; measured by analysis/integrator_limits.py)."""
    for dt in (1e-2, 5e-3):
        with pytest.raises(afcjax.ParameterError, match=r"config\.dt must be in \(0, 0\.002\] s, where the integrator "
                                                        r"is trusted"):
            afcjax.SimConfig(dt=dt)
    _walk().validate(afcjax.SimConfig(dt=1e-3))  # within the bound, 1.35e-3 s on the default ground
    with pytest.raises(afcjax.ParameterError, match=r"config\.dt = 0\.0015 s is beyond the integrator's stable step "
                       r"on the ground k = 480000 N/m, c = 100 N\*s/m: .* = 0\.00135 s with m = 0\.15 kg.*Valid: config"
                       r"\.dt in \(0, 0\.00135\] s on this ground, or terrain\.unit_stiffness <= 4\.01e\+05 N/m"):
        afcjax.simulate(_walk(), cfg=afcjax.SimConfig(dt=1.5e-3))  # refused before any compile
    stiff = afcjax.stack([_walk(), _walk(k=1e8)])  # the batch's walk 1 is beyond the bound at the default dt
    with pytest.raises(afcjax.ParameterError, match=r"k = 1e\+08 N/m"):
        stiff.validate(afcjax.SimConfig())
    stiff.validate()  # without a time step only the per-walk checks run


def test_the_time_step_bound_holds_for_every_posture():
    """limits.foot_mass_bound is below the foot's effective mass 1 / lambda_max(J_n M^-1 J_n^T) at random postures."""
    import jax
    import jax.numpy as jnp

    from afcjax.physics import contact, dynamics
    from afcjax.physics.limits import foot_mass_bound

    for robot in (afcjax.uabot(), afcjax.uabot(shank_mass=0.3, thigh_mass=5.0, shank_com=0.2)):
        def mass(q):
            j = contact.foot_jacobian(robot, q)[jnp.array([0, 2])]
            return 1.0 / jnp.linalg.eigvalsh(j @ jnp.linalg.solve(dynamics.mass_matrix(robot, q), j.T))[-1]

        q = np.random.default_rng(0).uniform([-1, 0.2, -3.1, -3.1, -3.1, -3.1], [1, 0.8, 3.1, 3.1, 3.1, 3.1], (2000, 6))
        assert float(jnp.min(jax.vmap(mass)(jnp.asarray(q, jnp.float32)))) > 0.99 * float(foot_mass_bound(robot))


def test_a_ground_too_soft_to_carry_the_robot_is_refused():
    """-k 1e-3 reported foot_in_pothole on ground with no pothole: a step sank a foot terrain.pothole_depth, the
    fall-into-a-pothole test. Refused below 2 x weight / pothole_depth (6376.5 N/m; k = 4500 sank 20 mm)."""
    with pytest.raises(afcjax.ParameterError, match=r"terrain\.unit_stiffness = 0\.001 N/m cannot carry the robot: a "
                       r"step onto it sinks a foot up to 2 x weight / k = 1\.28e\+05 m \(weight 63\.8 N\).*valid: "
                       r"terrain\.unit_stiffness > 2 x weight / pothole_depth = 6376\.5 N/m"):
        _walk(k=1e-3).validate()
    with pytest.raises(afcjax.ParameterError, match=r"terrain\.unit_stiffness = 4500 N/m cannot carry the robot"):
        _walk(k=4500.0).validate()
    _walk(k=6500.0).validate()
    _walk(k=3000.0, pothole_depth=0.05).validate()  # a deeper fall test carries it


@pytest.mark.parametrize("change, message", [
    (lambda p: p.replace(terrain=p.terrain.replace(friction=np.array([0.8, 0.8]))),
     r"terrain\.friction must be one number per walk, shape \(\) .*got shape \(2,\)"),  # was accepted
    (lambda p: p.replace(terrain=p.terrain.replace(friction=np.array([0.8, 0.8, 0.8]))), r"got shape \(3,\)"),
    (lambda p: p.replace(robot=p.robot.replace(hip_mass=np.array([2.1, 2.1]))),
     r"robot\.hip_mass must be one number per walk, shape \(\) \(as the other robot fields"),
    (lambda p: p.replace(gait=p.gait.replace(clearance=np.array([[0.04]]))), r"gait\.clearance .* got shape \(1, 1\)"),
    (lambda p: p.replace(terrain=p.terrain.replace(pothole_start=np.float32(1e9), pothole_end=np.float32(1e9),
                                                   pothole_step=np.int32(10**9))),
     r"terrain\.pothole_start must have shape \(P,\), one entry per pothole"),
    (lambda p: p.replace(terrain=p.terrain.replace(unit_start=np.float32(0.0), unit_stiffness=np.float32(1e5),
                                                   unit_damping=np.float32(1.0))),
     r"terrain\.unit_start must have shape \(U,\)"),
    (lambda p: p.replace(robot=afcjax.broadcast(p.robot, 2)), r"robot, terrain and gait must describe the same walks.*"
                                                             r"got robot \(2,\), terrain \(\), gait \(\)"),
])
def test_leaf_shapes_are_checked_with_a_sentence(change, message):
    """Issue 37 item 7: friction of shape (2,) was accepted, other shapes ended in raw TypeError / IndexError."""
    with pytest.raises(afcjax.ParameterError, match=message):
        afcjax.simulate(change(_walk()), max_cycles=1, max_time=0.01)


@pytest.mark.parametrize("potholes", [[1.0, 0.2, 3], [(1.0,)], [["a", 1]], [(1.0, 0.2), (2.0,)], "1.0:0.2", {"x": 1}])
def test_malformed_potholes_are_a_sentence(potholes):
    """Issue 37 item 7: terrain.args.potholes of a sweep spec (the ground builder) and the API's ground(potholes=)."""
    with pytest.raises(afcjax.ParameterError, match=r"terrain potholes must be a list of \[start, width\] pairs in m"):
        afcjax.ground([-1e9], [48e4], [100.0], potholes=potholes)


def test_the_docs_name_the_verified_reader_of_sweep_results():
    """Issue 37 item 7: the docs named pyarrow.parquet.read_table as a reader of sweep results; it checks no
    checksum (96 of 1,551 single-bit flips read silently) and reads stray files. They name
    afcjax.sweep.store.read_results, and every mention of read_table says what it does not check."""
    root = os.path.join(os.path.dirname(__file__), "..")
    for name in ("README.md", "docs/sweeps.md", "docs/scale-out.md"):
        text = " ".join(open(os.path.join(root, name)).read().split())
        for hit in re.finditer(r"read_table", text):
            around = text[max(0, hit.start() - 300): hit.end() + 300]
            assert "checks nothing" in around or "would read as rows" in around, (name, around)
    assert "Read with `afcjax.sweep.store.read_results(DIR)`" in " ".join(open(os.path.join(root, "docs/sweeps.md")).read().split())


# --- issue 37 item 8: a sentence, not a traceback ----------------------------------------------------------------


@pytest.mark.parametrize("argv", [["walk", "--plot", "w.png"], ["export-mjcf", "--out", "w.xml"], ["mjx-check"],
                                  ["reproduce", "fig5", "--out", "o"], ["map", "d", "--x", "k", "--y", "c", "--out", "m.png"],
                                  ["sweep", "s.toml", "--out", "d"]])
@pytest.mark.parametrize("failure, code, line", [
    (OSError(28, "No space left on device", "out/fig.png"), 1,
     "error: No space left on device (ENOSPC) at 'out/fig.png': free some space; the file being written is not left "
     "behind"),
    (KeyboardInterrupt(), 130, "interrupted (Ctrl-C); every file it wrote is whole"),
    (__import__("concurrent.futures.process").futures.process.BrokenProcessPool("gone"), 1,
     "error: a worker process died (killed, or out of memory?)"),
])
def test_system_failures_of_every_command_are_one_line(argv, failure, code, line, monkeypatch, capsys):
    """A full disk (walk --plot, map), Ctrl-C and a killed worker process were tracebacks: main() turns them into
    one line on stderr naming the command and a nonzero exit code."""
    import afcjax.cli as cli

    build = cli.build_parser

    def failing_parser():
        parser = build()
        for action in parser._subparsers._group_actions[0].choices.values():
            action.set_defaults(func=lambda args: (_ for _ in ()).throw(failure))
        return parser

    monkeypatch.setattr(cli, "build_parser", failing_parser)
    assert main(argv) == code
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"afcjax {argv[0]}: ") and line in err, err


@pytest.mark.parametrize("option, path, folder, message", [
    ("--out", "", True, "--out must name a folder; got an empty name"),
    ("--plot", " ", False, "--plot must name a file; got an empty name"),
    ("--out", "x" * 5000, True, "cannot create the folder: its absolute path is 5"),  # over PATH_MAX
    ("--out", "a/" + "x" * 300 + "/b", True, "cannot create the folder: a name in it is 300 bytes long; the "
                                             "filesystem takes names of at most 255 bytes"),
    ("--plot", "y" * 300 + ".png", False, "cannot create the file: a name in it is 304 bytes long"),
])
def test_empty_and_overlong_outputs_are_refused_before_anything_is_made(option, path, folder, message, tmp_path,
                                                                       monkeypatch):
    """Issue 37 item 8: --out "" and a 5000-character --out were tracebacks (and left 20 nested folders)."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(afcjax.ParameterError, match=re.escape(message)):
        check_writable(option, path, folder=folder)
    assert main(["reproduce", "fig5", "--out", path]) == 2 if folder else True
    assert list(tmp_path.iterdir()) == []
