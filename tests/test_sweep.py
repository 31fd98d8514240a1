"""Sweep specs, chunked execution, resume after SIGKILL, stability maps (afcjax sweep / afcjax map).

JIT budget: every run uses one tiny spec (3 cycles); the in-process runs compile one program (8 walks,
1 device), the subprocess runs one more (16 walks on 2 forced host devices), shared through a
persistent compilation cache.
"""
import errno
import io
import json
import re
import os
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from afcjax import cli
from afcjax.sim.records import WalkResult
from afcjax.sweep import identity as sweep_identity
from afcjax.sweep import maps, stats
from afcjax.sweep import registry
from afcjax.sweep import outcomes as sweep_outcomes
from afcjax.sweep import plan as sweep_plan
from afcjax.sweep import run as sweep_run
from afcjax.sweep import spec as sweep_spec
from afcjax.sweep import store as sweep_store
from afcjax.sweep.builder import WalkBuilder
from afcjax.sweep.spec import SpecError
from afcjax.validation import ParameterError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

TINY = """
[sweep]
name = "tiny"
max_cycles = 3
max_time = 4.0

[terrain]
builder = "ground"
args = { unit_start = [-1e9], stiffness = [48e4], damping = [100.0], n_potholes = 1 }

[[axes]]
"terrain.args.potholes" = [[], [[0.45, 0.25]]]   # the third footfall (x ~ 0.53 m) lands in the pothole

[[axes]]
mode = "product"
"terrain.stiffness" = [3e4, 48e4]
"terrain.damping" = [200.0, 51200.0]
"gait.final_com_x" = [0.09, 0.11]
"""
N_TINY = 16


def _write(tmp_path, text, name="spec.toml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def _parse(text):
    import tomllib

    return sweep_spec.parse(tomllib.loads(text))


def _rows(out_dir) -> pd.DataFrame:
    return sweep_store.read_results(out_dir).to_pandas()


# --- spec parsing and expansion (no simulation) ---------------------------------------------------


def test_table3x4_spec_expands_product_first_axis_slowest():
    spec = sweep_spec.load(os.path.join(ROOT, "sweeps", "table3x4-fixed.toml"))
    assert spec.n_walks == 25 and spec.max_cycles == 30
    points = [spec.point(i) for i in range(spec.n_walks)]
    assert points[0] == {"terrain.stiffness": 3e4, "terrain.damping": 200.0}
    assert points[1] == {"terrain.stiffness": 3e4, "terrain.damping": 800.0}
    assert points[24] == {"terrain.stiffness": 48e4, "terrain.damping": 51200.0}
    assert {a.scale for a in spec.axes} == {"log"}
    plan = sweep_plan.make_plan(spec, chunk_size=8)
    assert [len(c.walks) for c in plan.chunks] == [8, 8, 8, 1] and plan.n_groups == 1


def test_every_shipped_spec_parses_and_validates():
    for name in sorted(n for n in os.listdir(os.path.join(ROOT, "sweeps")) if n.endswith(".toml")):  # not terrains/
        spec = sweep_spec.load(os.path.join(ROOT, "sweeps", name))
        sweep_plan.make_plan(spec, chunk_size=64, max_walks=1000)  # Monte Carlo specs hold up to 1e6 walks


def _leaves_equal(a, b):
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    return jax.tree.structure(a) == jax.tree.structure(b) and all(
        np.array_equal(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)) for x, y in zip(la, lb))


def test_fig5_spec_builds_the_walks_of_reproduce_with_the_anchor_following_the_strategy():
    from afcjax.control.strategy import PotholeStrategy
    from afcjax.paper import reproduce

    spec = sweep_spec.load(os.path.join(ROOT, "sweeps", "fig5.toml"))
    assert spec.n_walks == 36 and spec.max_cycles == 20
    builder = WalkBuilder(spec)
    for i, (label, expected) in enumerate(reproduce.fig5_cases()):
        point = spec.point(i)
        assert (point["strategy"], point["terrain.args.width"]) == (label["variant"], label["width"])
        policy, params = builder(point)
        assert policy == PotholeStrategy() and _leaves_equal(params, expected)
    plan = sweep_plan.make_plan(spec, chunk_size=16)
    assert plan.n_groups == 1
    names = [n for c in plan.chunks for n in sweep_outcomes.param_column(spec, [spec.point(w) for w in c.walks],
                                                                       plan.batches[c.index], "strategy")]
    assert names == [spec.point(i)["strategy"] for i in range(36)]


def test_tables5_9_fixed_spec_walks_fig6_without_the_controller_on_every_table_set():
    """Issue 17: the Tables 5-9 grounds without the controller; its printed 5-6-7 and 5-8-9 walks are
    Fig. 6's "without" walks (``reproduce.fig6_cases``), and all 8 share one program."""
    from afcjax.paper import reproduce

    spec = sweep_spec.load(os.path.join(ROOT, "sweeps", "tables5-9-fixed.toml"))
    assert spec.n_walks == 8 and spec.max_cycles == 37
    plan = sweep_plan.make_plan(spec, chunk_size=8)
    assert plan.n_groups == 1 and plan.policies[0].base == "fixed"
    builder = WalkBuilder(spec)
    points = [spec.point(i) for i in range(spec.n_walks)]
    assert {(p["terrain.args.name"], p["terrain.args.damping_unit"]) for p in points} == {
        (name, unit) for name in ("table5-6-7", "table5-8-9", "table5-6-9", "table5-8-7") for unit in ("printed", "slip")}
    for label, expected in reproduce.fig6_cases()["without"]:
        (i,) = [i for i, p in enumerate(points) if p == {"terrain.args.name": label["tables"],
                                                          "terrain.args.damping_unit": "printed"}]
        assert _leaves_equal(builder(points[i])[1], expected)


def test_fig6_table3x4_and_montecarlo_strategy_specs():
    from afcjax.paper import scenario

    fig6 = sweep_spec.load(os.path.join(ROOT, "sweeps", "fig6.toml"))
    plan = sweep_plan.make_plan(fig6, chunk_size=8)
    assert fig6.n_walks == 4 and plan.n_groups == 2 and [p.base for p in plan.policies] == ["fixed", "afc"]
    _, without = WalkBuilder(fig6)(fig6.point(0))
    takeoff = scenario.preset("table5-6-7", placement=scenario.Placement(anchor="takeoff")).terrain
    assert _leaves_equal(without.terrain, takeoff)
    assert sweep_outcomes.column_types(fig6)["strategy"] == pa.string()
    assert [registry.strategy_names(plan.batches[c.index].policy, 2) for c in plan.chunks] == [["none"] * 2, ["both"] * 2]
    grid = sweep_spec.load(os.path.join(ROOT, "sweeps", "table3x4-widths-strategies.toml"))
    assert grid.n_walks == 900 and grid.point(899) == {
        "strategy": "both", "terrain.args.stiffness": 48e4, "terrain.args.damping": 51200.0, "terrain.args.width": 0.27}
    mc = sweep_spec.load(os.path.join(ROOT, "sweeps", "montecarlo-terrains.toml"))
    plan = sweep_plan.make_plan(mc, chunk_size=8, max_walks=16)
    assert mc.n_walks == 10**6 and plan.n_walks == 16 and plan.n_groups == 1
    batch = plan.batches[0]
    assert np.all(batch.policy.step_length_control == 1.0) and np.all(batch.policy.velocity_control == 1.0)
    assert len({tuple(k) for k in batch.terrain.unit_stiffness}) == 8  # one terrain per seed


@pytest.mark.parametrize(
    "text, message",
    [
        ("[controller]\nname = 'afc'\n[[axes]]\nstrategy = ['both']\n", "strategy = 'both' needs the 'strategy' controller"),
        ("[controller]\nname = 'strategy'\n[[axes]]\nstrategy = ['all']\n", "strategy 'all' is not a variant"),
        ("[controller]\nname = 'strategy'\n[terrain]\nbuilder = 'fig5'\nargs = { width = 0.2 }\n[params]\n"
         "strategy = 'both'\n[[axes]]\n'terrain.args.anchor' = ['landing']\n", "'terrain.args.anchor': set by the 'strategy' key"),
        ("[controller]\nname = 'strategy'\nparams = { velocity_control = 1.0 }\n[params]\nstrategy = 'none'\n",
         "params.velocity_control: set by the 'strategy' key"),
        ("[terrain]\nbuilder = 'random'\nargs = { seed = 1, widths = [0.2, 0.3] }\n",
         "unknown TerrainDistribution field.*'widths'"),
    ],
)
def test_strategy_errors_name_the_key(text, message):
    with pytest.raises(SpecError, match=message):
        sweep_plan.make_plan(_parse(text), chunk_size=4)


def test_planning_in_processes_gives_the_same_plan(monkeypatch):
    spec = sweep_spec.load(os.path.join(ROOT, "sweeps", "montecarlo-terrains.toml"))
    serial = sweep_plan.make_plan(spec, chunk_size=8, max_walks=24)
    monkeypatch.setattr(sweep_plan, "PLAN_SPAN", 8)
    parallel = sweep_plan.make_plan(spec, chunk_size=8, max_walks=24, jobs=2)
    assert parallel.chunks == serial.chunks and parallel.policies == serial.policies
    assert all(_leaves_equal(parallel.batches[i], serial.batches[i]) for i in serial.batches)


def test_zip_and_product_groups_and_generators():
    spec = _parse("""
[sweep]
seed = 7
[[axes]]
mode = "zip"
"gait.final_com_x" = { linspace = [0.09, 0.11], num = 3 }
"terrain.stiffness" = { logspace = [1e4, 1e6], num = 3 }
[[axes]]
gait = { step_length = [0.17, 0.18] }      # nested table = dotted path
""")
    assert spec.n_walks == 6
    assert [a.path for a in spec.axes] == ["gait.final_com_x", "terrain.stiffness", "gait.step_length"]
    assert spec.point(0) == {"gait.final_com_x": 0.09, "terrain.stiffness": 1e4, "gait.step_length": 0.17}
    assert spec.point(3) == pytest.approx({"gait.final_com_x": 0.10, "terrain.stiffness": 1e5, "gait.step_length": 0.18})
    assert spec.axes[1].scale == "log" and spec.axes[0].scale == "linear"


def test_random_draws_are_seeded():
    text = '[sweep]\nseed = {seed}\n[[axes]]\nmode = "zip"\n"terrain.damping" = {{ loguniform = [200.0, 51200.0], num = 50 }}\n'
    a, b, c = (_parse(text.format(seed=s)) for s in (1, 1, 2))
    va = np.array(a.axes[0].values)
    assert np.array_equal(va, b.axes[0].values) and not np.array_equal(va, c.axes[0].values)
    assert va.min() >= 200.0 and va.max() <= 51200.0 and a.axes[0].scale == "log"
    assert a.hash == b.hash != c.hash


@pytest.mark.parametrize(
    "text, message",
    [
        ("[swep]\nname = 'x'\n", "unknown top-level key 'swep'"),
        ("[sweep]\nmax_cycle = 3\n", "unknown key sweep.max_cycle"),
        ("[sweep]\nmax_cycles = 0\n", "sweep.max_cycles must be an integer in [1, 10000]"),
        ("[sweep]\ncontact_onset = 'late'\n", "sweep.contact_onset must be one of"),
        ("[controller]\nname = 'nope'\n", "controller 'nope' is not registered"),
        ("[[axes]]\nmode = 'zip'\n'gait.step_length' = [0.17, 0.18]\n'gait.final_com_x' = [0.1]\n",
         "axes[0]: zipped axes must have one length"),
        ("[[axes]]\n'gait.step_length' = { linspace = [0.1, 0.2] }\n", "axes[0] key 'gait.step_length': linspace needs an integer num"),
        ("[[axes]]\n'terrain.damping' = { logspace = [0.0, 10.0], num = 3 }\n", "logspace bounds must be > 0"),
        ("[params]\n'gait.step_length' = 0.2\n[[axes]]\n'gait.step_length' = [0.17]\n", "already set in params"),
        # issue 37 item 7: numpy tracebacks, or accepted
        ("[[axes]]\n'terrain.damping' = { uniform = [200.0, 800.0], num = 3, seed = -5 }\n",
         "axes[0] key 'terrain.damping': uniform seed must be an integer in [0, 9223372036854775807]; got -5"),
        ("[[axes]]\n'terrain.damping' = { loguniform = [200.0, 800.0], num = 3, seed = 1.5 }\n",
         "loguniform seed must be an integer in [0, 9223372036854775807]; got 1.5"),
        ("[[axes]]\n'terrain.damping' = { uniform = [200.0, 800.0], num = 3, seed = true }\n", "got True"),
        ("[[axes]]\n'terrain.args.seed' = { range = [0, 10, 0] }\n",
         "axes[0] key 'terrain.args.seed': range step must be a non-zero integer; got [0, 10, 0]"),
        ("[[axes]]\n'terrain.args.seed' = { range = [0, true] }\n", "range must be [start, stop] or"),
        ("[[axes]]\n'gait.clearance' = { uniform = [5, 1], num = 3 }\n",
         "axes[0] key 'gait.clearance': uniform draws from [low, high], low < high; got [5, 1]"),
        ("[[axes]]\n'gait.clearance' = { linspace = [0.01, inf], num = 3 }\n", "linspace must be [low, high] finite"),
        ("[[axes]]\n'terrain.stiffness' = [3e4, 6e4]\n'terrain.args.stiffness' = [[1e5], [2e5]]\n",
         "axes[0] key 'terrain.args.stiffness': every ground unit's value is set by 'terrain.stiffness' in axes[0]"),
        ("[params]\n'terrain.unit_damping' = 5.0\n[[axes]]\n'terrain.args.damping' = [[1.0], [2.0]]\n",
         "set by 'terrain.unit_damping' in params after the builder"),
        ("[sweep]\ndt = 5e-3\n", "sweep.dt must be a number in (0, 0.002]; got 0.005"),  # the integrator's range
    ],
)
def test_spec_errors_name_the_key(text, message):
    with pytest.raises(SpecError, match=message.replace("[", r"\[").replace("(", r"\(")):
        _parse(text)


@pytest.mark.parametrize(
    "text, message",
    [
        ("[[axes]]\n'gait.foo' = [1.0]\n", "unknown parameter path 'gait.foo'"),
        ("[[axes]]\n'policy.desired_speed' = [0.5]\n", "the controller has no parameters"),
        ("[[axes]]\n'terrain.stiffness' = [3e4, -1.0]\n", "walk 1 (terrain.stiffness = -1.0): terrain.unit_stiffness must be in"),
        ("[controller]\nname = 'afc'\n[[axes]]\n'policy.desired_speed' = [0.6, 9.0]\n", "walk 1 .*afc.desired_speed must be in"),
        ("[[axes]]\n'robot.with_cage' = [1]\n", "robot.with_cage is a static choice of type bool"),
        ("[terrain]\nbuilder = 'flat'\nargs = { stiffness = 1e4 }\n", "terrain builder 'flat'"),
        # the sweep's time step against each walk's ground (physics.limits), not only the ground alone
        ("[sweep]\ndt = 2e-3\n[[axes]]\n'terrain.stiffness' = [3e4, 6e6]\n",
         "walk 1 (terrain.stiffness = 6000000.0): config.dt = 0.002 s is beyond the integrator's stable step"),
    ],
)
def test_parameter_errors_are_found_before_any_work(text, message):
    with pytest.raises(SpecError, match=message.replace("(", r"\(").replace(")", r"\)")):
        sweep_plan.make_plan(_parse(text), chunk_size=4)


def test_static_choices_become_program_groups():
    spec = _parse("""
[[axes]]
"robot.with_cage" = [false, true]
"controller" = ["fixed", { name = "afc", label = "afc-0.6", params = { desired_speed = 0.6 } }]
"gait.final_com_x" = [0.09, 0.10, 0.11]
""")
    plan = sweep_plan.make_plan(spec, chunk_size=2)
    assert plan.n_walks == 12 and plan.n_groups == 4
    assert sorted(w for c in plan.chunks for w in c.walks) == list(range(12))
    assert all(len({(spec.point(w)["robot.with_cage"], spec.point(w)["controller"]["label"]) for w in c.walks}) == 1
               for c in plan.chunks)


def test_registered_and_imported_builders(monkeypatch):
    monkeypatch.setitem(registry.TERRAIN_BUILDERS, "soft", lambda damping: registry.flat(1e4, damping))
    spec = _parse("[terrain]\nbuilder = 'soft'\nargs = { damping = 50.0 }\n")
    _, params = WalkBuilder(spec)({})
    assert float(params.terrain.unit_stiffness[0]) == 1e4
    # an installed package's entry point (group afcjax.terrain_builders) is a builder too
    import importlib.metadata

    ep = importlib.metadata.EntryPoint(name="ep_flat", value="afcjax.physics.terrain:flat", group=registry.ENTRY_POINT_GROUP)
    monkeypatch.setattr(importlib.metadata, "entry_points",
                        lambda group=None: [ep] if group == registry.ENTRY_POINT_GROUP else [])
    spec = _parse("[terrain]\nbuilder = 'ep_flat'\nargs = { stiffness = 2e4, damping = 5.0 }\n")
    _, params = WalkBuilder(spec)({})
    assert float(params.terrain.unit_damping[0]) == 5.0


@pytest.mark.parametrize("name", ["os:system", "afcjax.physics.terrain:flat"])
def test_a_spec_cannot_name_an_arbitrary_function(name):
    """Issue 13 item 11: builder = "os:system" ran any code; builders come from the registry or entry points."""
    with pytest.raises(ParameterError, match="is not registered"):
        registry.terrain_builder(name)


def test_cli_reports_spec_errors_with_exit_2(tmp_path, capsys):
    path = _write(tmp_path, "[sweep]\nmax_cycles = 3\nspeed = 1\n")
    assert cli.main(["sweep", path, "--out", str(tmp_path / "out")]) == 2
    assert "unknown key sweep.speed" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    assert cli.main(["sweep", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "out")]) == 2


def test_wilson_interval_reference_values():
    low, high = stats.wilson_interval([0, 5, 10, 0], [10, 10, 10, 0])
    np.testing.assert_allclose(low[:3], [0.0, 0.236593, 0.722467], atol=1e-6)
    np.testing.assert_allclose(high[:3], [0.277533, 0.763407, 1.0], atol=1e-6)
    assert np.isnan(low[3]) and np.isnan(high[3])


def test_monte_carlo_draws_are_binned_with_log_edges():
    rng = np.random.default_rng(0)
    df = pd.DataFrame({
        "terrain.stiffness": np.exp(rng.uniform(np.log(3e4), np.log(48e4), 400)),
        "terrain.damping": np.exp(rng.uniform(np.log(200), np.log(51200), 400)),
        "success": rng.uniform(size=400) < 0.7,
    })
    manifest = {"axes": {c: {"kind": "loguniform", "scale": "log"} for c in ("terrain.stiffness", "terrain.damping")}}
    summary = maps.aggregate(df, manifest, "k", "c", None, "success", bins=4)
    assert summary.x.scale == "log" and len(summary.x.labels) == 4
    np.testing.assert_allclose(summary.x.edges[[0, -1]], [df["terrain.stiffness"].min(), df["terrain.stiffness"].max()])
    t = summary.table
    assert t["n"].sum() == 400 and len(t) == 16
    assert np.all((t["ci_low"] <= t["p"]) & (t["p"] <= t["ci_high"]))


# --- runs ------------------------------------------------------------------------------------------


def _cli_process(cache_dir, *args):
    """`afcjax ARGS` in a subprocess on the reference's 2 host devices (bit-identical rows)."""
    env = dict(os.environ)
    env.update(
        XLA_FLAGS="--xla_force_host_platform_device_count=2",
        JAX_COMPILATION_CACHE_DIR=cache_dir,
        JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
    )
    cmd = [sys.executable, "-m", "afcjax.cli", *args]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _sweep_process(spec_path, out_dir, cache_dir, *extra):
    return _cli_process(cache_dir, "sweep", spec_path, "--out", out_dir, "--chunk-size", "4", *extra)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny spec and an uninterrupted run of it: chunk 4, 2 host devices, in a subprocess."""
    root = tmp_path_factory.mktemp("sweep")
    spec_path = _write(root, TINY)
    cache = str(root / "jax-cache")
    ref = str(root / "ref")
    proc = _sweep_process(spec_path, ref, cache)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert "16 walks in 4 chunks of 4" in out and "on 2 cpu device(s)" in out
    return {"root": root, "spec": spec_path, "cache": cache, "ref": ref}


def test_reference_rows_and_manifest(tiny):
    rows = _rows(tiny["ref"])
    assert rows["walk_index"].tolist() == list(range(N_TINY))
    flat = rows["terrain.args.potholes"] == "[]"
    assert rows.loc[flat, "success"].all() and (rows.loc[flat, "cycles"] == 3).all()
    fell = rows.loc[~flat]
    assert (~fell["success"]).all() and fell["fall_cause"].notna().all()
    assert (fell["fall_cycle"] == fell["cycles"] + 1).all() and rows.loc[flat, "fall_cycle"].isna().all()
    assert np.all(rows.loc[flat, "mean_speed"].between(0.4, 0.9))
    if "actuator_work" in WalkResult._fields:
        assert np.all(rows.loc[flat, "cost_of_transport"].between(0.01, 10.0))
    else:
        assert rows["cost_of_transport"].isna().all()
    manifest = sweep_store.read_manifest(tiny["ref"])
    assert manifest["complete"] and manifest["completed"] == [0, 1, 2, 3]
    meta = json.loads(pq.read_schema(sweep_store.chunk_path(tiny["ref"], 0)).metadata[sweep_store.METADATA_KEY])
    assert meta["spec_hash"] == manifest["spec_hash"] == sweep_spec.load(tiny["spec"]).hash
    assert meta["chunk_size"] == 4 and meta["precision"] == "float32" and "jax" in meta["versions"]


@pytest.fixture(scope="module")
def local(tiny):
    """An uninterrupted run of the tiny spec in this process (chunk 4, this process's devices): the reference of
    the tests that break and resume runs in this process."""
    ref, fsyncs, fsync = str(tiny["root"] / "local-ref"), [], os.fsync
    with pytest.MonkeyPatch.context() as patch:  # count its fsyncs (every file written: the moments a disk can fill)
        patch.setattr(os, "fsync", lambda fd: fsyncs.append(fd) or fsync(fd))
        sweep_run.run_sweep(sweep_spec.load(tiny["spec"]), ref, chunk_size=4, progress=io.StringIO())
    return {"ref": ref, "rows": _rows(ref), "fsyncs": len(fsyncs)}


def test_results_do_not_depend_on_chunk_size_or_device_count(tiny, local, tmp_path):
    spec = sweep_spec.load(tiny["spec"])
    rows = {4: local["rows"]}
    out = str(tmp_path / "chunk8")
    manifest = sweep_run.run_sweep(spec, out, chunk_size=8)
    assert len(manifest["completed"]) == N_TINY // 8 and len(sweep_store.read_manifest(local["ref"])["completed"]) == 4
    rows[8] = _rows(out)
    pd.testing.assert_frame_equal(rows[4], rows[8])  # bit for bit on one device
    # 1 device here, 2 in the reference: same statuses and cycles; floats differ by float32 rounding (the
    # 2-device program fuses differently), which the unstable gait amplifies over the cycles
    # (docs/mjx-crosscheck.md section 6: 70-120-fold between 0.5 and 1 s): up to 1.1 % in u_f_error_rel on
    # one walk since the crossing contact onset (053eaa5), hence 3e-2 (it was 1e-2).
    pd.testing.assert_frame_equal(rows[4], _rows(tiny["ref"]), check_exact=False, rtol=3e-2, atol=1e-5)
    assert rows[4]["cycles"].tolist() == _rows(tiny["ref"])["cycles"].tolist()
    assert rows[4]["status"].tolist() == _rows(tiny["ref"])["status"].tolist()


def test_resume_after_sigkill_mid_run_matches_uninterrupted(tiny, capsys):
    run = str(tiny["root"] / "killed")
    proc = _sweep_process(tiny["spec"], run, tiny["cache"])
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        manifest = sweep_store.read_manifest(run) if os.path.exists(os.path.join(run, "manifest.json")) else None
        if manifest and manifest["completed"]:
            break
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate()
    killed = sweep_store.read_manifest(run)
    assert 1 <= len(killed["completed"]) < 4 and not killed["complete"], killed["completed"]

    assert cli.main(["sweep", tiny["spec"], "--out", run, "--chunk-size", "4"]) == 2  # no silent overwrite
    assert "pass --resume" in capsys.readouterr().err

    resumed = _sweep_process(tiny["spec"], run, tiny["cache"], "--resume")
    out, err = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, err
    rows = _rows(run)
    assert rows["walk_index"].is_unique
    pd.testing.assert_frame_equal(rows, _rows(tiny["ref"]))
    assert not [f for f in os.listdir(os.path.join(run, "results")) if f.startswith(".")]


# Random grounds in 4 planning spans (PLAN_SPAN walks each), so that --jobs 2 starts its workers.
PLANNED_IN_SPANS = 4 * sweep_plan.PLAN_SPAN


def _one_line_error(err: str, what: str) -> str:
    """The error line that ends a stopped sweep's stderr (after its progress lines), checked to be one line
    starting with ``afcjax sweep: error: WHAT`` and no traceback above it."""
    assert "Traceback" not in err, err
    line = err.rstrip("\n").splitlines()[-1]
    assert line.startswith(f"afcjax sweep: error: {what}"), err
    return line


def _leftovers(out) -> list[str]:
    """Temporaries and a lock left in a sweep folder (names relative to it)."""
    return sorted(str(p.relative_to(out)) for p in out.rglob(".*") if ".tmp-" in p.name or p.name == sweep_store.LOCK)


def test_a_full_disk_at_random_moments_ends_in_one_line_and_resumes_to_the_same_rows(tiny, local, tmp_path,
                                                                                     monkeypatch, capsys):
    """Issue 37 item 8: a full disk during a sweep was an `OSError 28` traceback. The disk fills (ENOSPC) at the
    k-th file flush of the run for 4 random k among all of them (the lock, chunks and manifests): each run
    ends in one line naming the error, what is kept and how to continue, leaves no temporary, no lock and a
    consistent folder (none at all when nothing was recorded) and nothing outside it; run again, it gives
    the uninterrupted rows."""
    fsync = os.fsync
    rng = np.random.default_rng(37)
    for k in sorted(rng.choice(np.arange(1, local["fsyncs"] + 1), size=4, replace=False)):
        out = tmp_path / f"full-{k}"
        outside, calls = _files(tmp_path, leave_out=out), []

        def full(fd, k=k):
            calls.append(fd)
            if len(calls) == k:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            fsync(fd)

        monkeypatch.setattr(os, "fsync", full)
        argv = ["sweep", tiny["spec"], "--out", str(out), "--chunk-size", "4"]
        assert cli.main(argv) == 1, k
        monkeypatch.setattr(os, "fsync", fsync)
        line = _one_line_error(capsys.readouterr().err, "No space left on device (ENOSPC)")
        assert ": free some space; " in line
        if out.exists():
            assert "chunk(s) are recorded in" in line and f"--out {out} --resume` continues" in line, line
            assert _leftovers(out) == [] and sweep_store.verify(str(out)).intact
        else:
            assert "no chunk was recorded and nothing is kept: run the same command again" in line
        assert _files(tmp_path, leave_out=out) == outside
        assert cli.main(argv + (["--resume"] if out.exists() else [])) == 0, capsys.readouterr().err
        pd.testing.assert_frame_equal(_rows(str(out)), local["rows"])


def test_ctrl_c_and_a_killed_planning_process_end_in_one_line(tiny, local, tmp_path, monkeypatch, capsys):
    """Issue 37 item 8: Ctrl-C was a KeyboardInterrupt traceback, a killed planning worker (--jobs) a
    BrokenProcessPool one. Ctrl-C in the third chunk: exit 130, one line, two chunks kept, the resume gives
    the uninterrupted rows; a planning worker killed (SIGKILL) mid-plan: one line, exit 1, no folder left."""
    out = tmp_path / "ctrl-c"
    run_chunk, chunks = sweep_run.run_chunk, []

    def interrupted(*args, **kwargs):
        chunks.append(args[1])
        if len(chunks) == 3:
            raise KeyboardInterrupt
        return run_chunk(*args, **kwargs)

    monkeypatch.setattr(sweep_run, "run_chunk", interrupted)
    assert cli.main(["sweep", tiny["spec"], "--out", str(out), "--chunk-size", "4"]) == 130
    line = _one_line_error(capsys.readouterr().err, "interrupted (Ctrl-C); 2 of 4 chunk(s) are recorded in")
    assert line.endswith(f"`afcjax sweep {tiny['spec']} --out {out} --resume` continues")
    assert _leftovers(out) == [] and sweep_store.verify(str(out)).intact
    monkeypatch.setattr(sweep_run, "run_chunk", run_chunk)
    assert cli.main(["sweep", tiny["spec"], "--out", str(out), "--resume"]) == 0
    pd.testing.assert_frame_equal(_rows(str(out)), local["rows"])

    spec = _write(tmp_path, '[sweep]\nmax_cycles = 2\n[terrain]\nbuilder = "random"\nargs = { seed = 0 }\n'
                            f'[[axes]]\n"terrain.args.seed" = {{ range = [0, {PLANNED_IN_SPANS}] }}\n', "planning.toml")
    planned = tmp_path / "planning"
    proc = subprocess.Popen([sys.executable, "-m", "afcjax.cli", "sweep", spec, "--out", str(planned), "--jobs", "2"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    workers, deadline = [], time.time() + 120
    while not workers and time.time() < deadline and proc.poll() is None:
        workers = _proc_children(proc.pid, "spawn_main")
        time.sleep(0.1)
    assert workers, "no planning worker was seen"
    os.kill(workers[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    _one_line_error(err, "a planning process (--jobs) died (killed, or out of memory?); no chunk was recorded")
    assert not planned.exists()


def test_sigint_mid_run_ends_in_one_line(tiny):
    """A real SIGINT (Ctrl-C) to a sweep process once its first chunk is recorded: exit 130 and one line, no
    traceback, an intact folder to resume (the in-process Ctrl-C test resumes one to the uninterrupted rows)."""
    run = str(tiny["root"] / "sigint")
    proc = _sweep_process(tiny["spec"], run, tiny["cache"])
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None and _stage(run) in ("none", "0/4"):
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    line = _one_line_error(err, "interrupted (Ctrl-C); ")
    assert "chunk(s) are recorded in" in line and line.endswith("--resume` continues")
    assert _leftovers(tiny["root"] / "sigint") == [] and sweep_store.verify(run).intact


@pytest.mark.parametrize("out", [
    os.path.join("a", "b", "x" * 300, "out"),  # a name longer than NAME_MAX (255 bytes)
    os.path.join(*["d" * 200] * 25, "out"),  # names of 200 bytes, the path longer than PATH_MAX (4096)
    "",
])
def test_an_out_that_cannot_be_made_is_a_sentence_and_leaves_no_folder(tiny, tmp_path, monkeypatch, capsys, out):
    """Issue 37 item 8: an over-long --out was an OSError traceback and left 20 nested folders behind; --out ""
    was a FileNotFoundError. The command line and the API below its checks (``run_sweep``) both refuse with a
    sentence naming --out and leave nothing."""
    monkeypatch.chdir(tmp_path)
    assert cli.main(["sweep", tiny["spec"], "--out", out]) == 2
    err = capsys.readouterr().err
    assert err.startswith("afcjax sweep: error: --out") and len(err.splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == []
    if out:
        with pytest.raises(ParameterError, match=r"--out .*: cannot create the folder .* \(File name too long\)"):
            sweep_run.run_sweep(sweep_spec.load(tiny["spec"]), out, progress=io.StringIO())
        assert list(tmp_path.iterdir()) == []


def _stage(run):
    """Where a killed sweep left its folder: no manifest yet, k of 4 chunks, or complete."""
    manifest = sweep_store.read_manifest(run) if os.path.isdir(run) else None
    return "none" if manifest is None else "complete" if manifest["complete"] else f"{len(manifest['completed'])}/4"


@pytest.mark.slow
def test_fault_injection_kill_at_random_moments_then_resume(tiny):
    """Issue 13's fault-injection suite: 20 kills (SIGKILL) at random moments, from process start to the end of
    the run, in 10 chains: a sweep is killed, its resume is killed too (a kill of a resumed run), and a last
    resume finishes it; each dataset equals the uninterrupted run, walk by walk, with no duplicate."""
    ref = _rows(tiny["ref"])
    t0 = time.monotonic()
    timed = _sweep_process(tiny["spec"], str(tiny["root"] / "timed"), tiny["cache"])
    assert timed.wait(timeout=300) == 0
    duration = time.monotonic() - t0
    rng = np.random.default_rng(13)
    stages = []

    def start(run):
        return _sweep_process(tiny["spec"], run, tiny["cache"], *(("--resume",) if os.path.isdir(run) else ()))

    for chain in range(10):
        run = str(tiny["root"] / f"fault-{chain}")
        for _ in range(2):
            proc = start(run)
            time.sleep(rng.uniform(0.0, 1.1 * duration))
            proc.kill()
            proc.communicate()
            stages.append(_stage(run))
        resumed = start(run)
        _, err = resumed.communicate(timeout=300)
        assert resumed.returncode == 0, (chain, stages[-2:], err)
        rows = _rows(run)
        assert rows["walk_index"].is_unique, chain
        pd.testing.assert_frame_equal(rows, ref)
    assert len(stages) == 20 and len(set(stages)) >= 3, stages  # the kills landed at different stages of the run


def test_concurrent_starts_into_one_folder_run_once(tiny):
    """Issue 13: two sweeps started at once into one folder both computed everything and one's manifest record
    was lost; now one runs and the other is refused (exit 2) by the folder's lock or the finished manifest."""
    run = str(tiny["root"] / "concurrent")
    procs = [_sweep_process(tiny["spec"], run, tiny["cache"]) for _ in range(2)]
    results = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    assert sorted(code for code, _ in results) == [0, 2], results
    refused = next(err for code, err in results if code == 2)
    assert "in use by a running sweep" in refused or "already holds a sweep" in refused
    assert len(sweep_store.read_manifest(run)["sessions"]) == 1
    pd.testing.assert_frame_equal(_rows(run), _rows(tiny["ref"]))


def test_resume_refuses_a_changed_spec(tiny, capsys):
    changed = _write(tiny["root"], TINY.replace("max_time = 4.0", "max_time = 4.5"), "changed.toml")
    assert cli.main(["sweep", changed, "--out", tiny["ref"], "--resume"]) == 2
    assert "the spec changed since the sweep began (sweep.max_time: 4.5 in SPEC, 4.0 in the manifest)" in \
        capsys.readouterr().err
    assert cli.main(["sweep", tiny["spec"], "--out", tiny["ref"], "--resume", "--chunk-size", "8"]) == 2


def test_resume_refuses_a_product_group_with_its_keys_swapped(tiny, local, tmp_path, capsys):
    """Issue 37 item 2: a sweep stopped after 2 chunks, the two keys of a product group swapped in its spec, then
    --resume: accepted (the hash sorted the keys) and the rows mixed two walk orders. The hash now covers the
    spec as written, the refusal names the group and both orders and changes nothing; the spec as it was
    resumes to the uninterrupted rows. A manifest of format 1 (sorted hash) is continued only with the spec it
    stores, in the same order."""
    import shutil

    out = tmp_path / "swapped"
    shutil.copytree(local["ref"], out)
    manifest = sweep_store.read_manifest(str(out))
    sweep_store.write_manifest(str(out), dict(manifest, completed=[0, 1], complete=False))
    for chunk in (2, 3):
        os.unlink(sweep_store.chunk_path(str(out), chunk))
    lines = ['"terrain.stiffness" = [3e4, 48e4]\n', '"terrain.damping" = [200.0, 51200.0]\n']
    swapped = _write(tmp_path, TINY.replace(lines[0] + lines[1], lines[1] + lines[0]), "swapped.toml")
    assert sweep_spec.load(swapped).hash != sweep_spec.load(tiny["spec"]).hash
    before = _files(tmp_path)
    assert cli.main(["sweep", swapped, "--out", str(out), "--resume"]) == 2
    assert ("the spec changed since the sweep began (axes[1]: keys in another order ('mode', 'terrain.damping', "
            "'terrain.stiffness', 'gait.final_com_x' in SPEC, 'mode', 'terrain.stiffness', 'terrain.damping', "
            "'gait.final_com_x' in the manifest;") in capsys.readouterr().err
    assert _files(tmp_path) == before
    assert cli.main(["sweep", tiny["spec"], "--out", str(out), "--resume"]) == 0
    pd.testing.assert_frame_equal(_rows(str(out)), local["rows"])
    legacy = dict(sweep_store.read_manifest(str(out)), format=1,
                  spec_hash=sweep_identity.spec_hash(manifest["spec"], ordered=False))
    sweep_store.write_manifest(str(out), legacy)  # complete, as an earlier afcjax wrote it
    assert cli.main(["sweep", swapped, "--out", str(out), "--resume"]) == 2
    assert "keys in another order" in capsys.readouterr().err
    assert cli.main(["sweep", tiny["spec"], "--out", str(out), "--resume"]) == 0
    assert "already complete" in capsys.readouterr().out
    assert sweep_store.read_manifest(str(out))["spec_hash"] == legacy["spec_hash"]


def _ground_file(path):
    """A test builder: ``afcjax.physics.terrain.ground`` of the arguments in the JSON file ``path``."""
    with open(path) as f:
        return registry.ground(**json.load(f))


def test_an_edited_terrain_file_is_refused_and_its_resume_equals_the_uninterrupted_run(local, tmp_path, monkeypatch,
                                                                                     capsys):
    """Issue 37 item 3: a terrain file edited between two sessions of one sweep was read by --resume and nothing
    noticed. The manifest records the SHA-256 of every file the spec names; --resume, --verify and --repair
    refuse an edited one; restored, the resume gives the uninterrupted run's rows, and a spec moved with its
    files (same content) is accepted. The builder ``ground_file`` (registered here, its ``path`` a file
    argument) builds the tiny spec's grounds, so this reuses its compiled walk."""
    import shutil

    monkeypatch.setitem(registry.TERRAIN_BUILDERS, "ground_file", _ground_file)
    monkeypatch.setitem(registry.PATH_ARGS, "ground_file", ("path",))
    base = {"unit_start": [-1e9], "stiffness": [48e4], "damping": [100.0], "n_potholes": 1}
    files = {"flat.json": dict(base, potholes=[]), "pothole.json": dict(base, potholes=[[0.45, 0.25]])}
    spec_text = TINY.split("[terrain]")[0] + '[terrain]\nbuilder = "ground_file"\nargs = { path = "flat.json" }\n' \
        + '[[axes]]\n"terrain.args.path" = ["flat.json", "pothole.json"]\n' + "[[axes]]" + TINY.split("[[axes]]")[2]
    spec_dir = tmp_path / "spec"
    spec_dir.mkdir()
    for name, args in files.items():
        (spec_dir / name).write_text(json.dumps(args))
    spec = _write(spec_dir, spec_text)
    assert sweep_identity.named_files(sweep_spec.load(spec)) == {n: str(spec_dir / n) for n in files}
    ref, out = str(tmp_path / "ref"), tmp_path / "out"
    manifest = sweep_run.run_sweep(sweep_spec.load(spec), ref, chunk_size=4, progress=io.StringIO())
    assert manifest["files"]["pothole.json"]["sha256"] == sweep_identity.file_sha256(str(spec_dir / "pothole.json"))
    same = ["terrain.args.path", "terrain.builder"], ["terrain.args.potholes", "terrain.builder"]  # the rest: equal
    pd.testing.assert_frame_equal(_rows(ref).drop(columns=same[0]), local["rows"].drop(columns=same[1]))
    shutil.copytree(ref, out)  # as if stopped after 2 of its 4 chunks
    sweep_store.write_manifest(str(out), dict(manifest, completed=[0, 1], complete=False))
    for chunk in (2, 3):
        os.unlink(sweep_store.chunk_path(str(out), chunk))
    (spec_dir / "pothole.json").write_text(json.dumps(dict(base, potholes=[[0.45, 0.20]])))
    edited = _files(out)
    assert cli.main(["sweep", spec, "--out", str(out), "--resume"]) == 2
    assert (f"the file '{spec_dir / 'pothole.json'}' that the spec names as 'pothole.json' changed (SHA-256 "
            in capsys.readouterr().err)
    assert cli.main(["sweep", "--verify", str(out)]) == 1
    assert "files the spec names that changed since the sweep began (--resume and --repair refuse): '" in \
        capsys.readouterr().out
    assert cli.main(["sweep", "--verify", str(out), "--repair"]) == 2
    assert "changed since the sweep began, so recomputed chunks would run on other ground" in capsys.readouterr().err
    assert _files(out) == edited  # refused before any change
    (spec_dir / "pothole.json").write_text(json.dumps(files["pothole.json"]))
    assert cli.main(["sweep", spec, "--out", str(out), "--resume"]) == 0
    pd.testing.assert_frame_equal(_rows(str(out)), _rows(ref))
    assert cli.main(["sweep", "--verify", str(out)]) == 0
    assert "files the spec names: 2, unchanged" in capsys.readouterr().out
    moved = shutil.copytree(spec_dir, tmp_path / "moved")  # the spec with its files, elsewhere: same content
    assert cli.main(["sweep", str(moved / "spec.toml"), "--out", str(out), "--resume"]) == 0
    assert "already complete" in capsys.readouterr().out
    os.unlink(spec_dir / "flat.json")
    assert cli.main(["sweep", "--verify", str(out)]) == 0
    assert f"files the spec names, not found here (not checked): '{spec_dir / 'flat.json'}'" in capsys.readouterr().out
    assert cli.main(["sweep", spec, "--out", str(out), "--resume"]) == 2
    assert "that the spec names as 'flat.json' is missing since the sweep began" in capsys.readouterr().err


def test_fresh_run_refuses_unlisted_chunks_and_resume_needs_a_sweep(tiny, tmp_path, capsys):
    """Issue 13 item 3: chunks without a manifest were left beside a fresh run, so the documented reader
    (pyarrow.parquet.read_table(DIR/results)) returned 40 rows for 25 walks; item 11: --resume into a missing
    folder started afresh."""
    import shutil

    foreign = tmp_path / "foreign"
    shutil.copytree(os.path.join(tiny["ref"], sweep_store.RESULTS), foreign / sweep_store.RESULTS)
    assert cli.main(["sweep", tiny["spec"], "--out", str(foreign)]) == 2
    assert "but no manifest.json" in capsys.readouterr().err
    assert cli.main(["sweep", tiny["spec"], "--out", str(tmp_path / "missing"), "--resume"]) == 2
    assert "nothing to resume" in capsys.readouterr().err
    assert not (tmp_path / "missing").exists()


def test_one_sweep_per_folder_and_a_dead_holder_is_taken_over(tiny, tmp_path, capsys):
    """Issue 13 item 9: two sweeps into one folder both ran, and --resume during a live run was accepted."""
    import shutil

    out = tmp_path / "locked"
    shutil.copytree(tiny["ref"], out)
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / sweep_store.LOCK).write_text(str(holder.pid))
        assert cli.main(["sweep", tiny["spec"], "--out", str(out), "--resume"]) == 2
        assert f"in use by a running sweep (pid {holder.pid}" in capsys.readouterr().err
    finally:
        holder.kill()
        holder.wait()
    assert cli.main(["sweep", tiny["spec"], "--out", str(out), "--resume"]) == 0  # its holder died: stale
    assert not (out / sweep_store.LOCK).exists()
    assert _rows(str(out)).equals(_rows(tiny["ref"]))


# A lock taker for the test below: afcjax/sweep/lock.py loaded by its path (standard library only, so no JAX),
# then, for each trial, at its start time, take that trial's lock and, if taken, say so in `holders`; it exits
# once every taker is done (a holder that exits leaves a stale lock, which a late taker rightly takes over).
TAKER = """
import importlib.util, os, sys, time
spec = importlib.util.spec_from_file_location("sweep_lock", sys.argv[1])
lock = importlib.util.module_from_spec(spec)
spec.loader.exec_module(lock)
root, t0, step, trials, takers = sys.argv[2], float(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5]), int(sys.argv[6])
try:
    for t in range(trials):
        time.sleep(max(0.0, t0 + t * step - time.time()))
        if lock.take(os.path.join(root, str(t), ".lock")) is None:
            with open(os.path.join(root, "holders"), "a") as f:
                f.write(f"{t} {os.getpid()}\\n")
finally:
    open(os.path.join(root, f"done-{os.getpid()}"), "w").close()
    while sum(name.startswith("done-") for name in os.listdir(root)) < takers:
        time.sleep(0.01)
"""


def test_the_lock_has_one_holder_among_16_concurrent_takers(tmp_path):
    """Issue 37 item 4: the lock was created empty, then its pid written, and an empty lock counted as stale:
    8 processes taking it at once gave 2 holders in 6 of 30 trials. 16 processes take the lock of each of
    100 folders at the same moment and keep it; half the folders hold a stale lock (its process is gone), which
    they all try to take over at once. Every folder has exactly one holder."""
    import collections
    import socket

    from afcjax.sweep import lock

    trials, takers, step = 100, 16, 0.03  # s between two trials' start
    gone = int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                              text=True, check=True).stdout)  # an exited process
    for t in range(trials):
        (tmp_path / str(t)).mkdir()
        if t % 2:
            (tmp_path / str(t) / ".lock").write_text(json.dumps({"host": socket.gethostname(), "pid": gone,
                                                                 "start": 1, "since": "?"}))
    t0 = time.time() + 2.0  # every taker has started by then
    procs = [subprocess.Popen([sys.executable, "-I", "-c", TAKER, lock.__file__, str(tmp_path), str(t0), str(step),
                               str(trials), str(takers)]) for _ in range(takers)]
    codes = [p.wait(timeout=300) for p in procs]
    holders = collections.Counter(line.split()[0] for line in (tmp_path / "holders").read_text().splitlines())
    assert holders == {str(t): 1 for t in range(trials)}
    assert codes == [0] * takers


def _damage(path, how):
    data = path.read_bytes()
    if how == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "bit":
        i = len(data) // 2
        path.write_bytes(data[:i] + bytes([data[i] ^ 0x10]) + data[i + 1:])


@pytest.mark.parametrize("damage, n_damaged", [("truncate, empty, swap", 4), ("bit", 1), ("delete", 1)])
def test_damaged_chunks_are_never_read_and_resume_recomputes_them(tiny, tmp_path, damage, n_damaged):
    """Issue 13 item 4: a truncated, zero-byte or swapped chunk made --resume a traceback every time, and a single
    flipped bit was read back silently. The manifest's checksums catch all of them."""
    import shutil

    out = tmp_path / "damaged"
    shutil.copytree(tiny["ref"], out)
    chunk = lambda i: out / sweep_store.RESULTS / f"chunk-{i:06d}.parquet"  # noqa: E731
    if damage == "truncate, empty, swap":
        _damage(chunk(0), "truncate")
        _damage(chunk(1), "empty")
        a, b = chunk(2).read_bytes(), chunk(3).read_bytes()
        chunk(2).write_bytes(b)
        chunk(3).write_bytes(a)
    elif damage == "bit":
        _damage(chunk(1), "bit")
    else:
        chunk(3).unlink()
    with pytest.raises(sweep_store.DamagedSweep, match="damaged .checksum.*recomputes them"):
        sweep_store.read_results(str(out))
    proc = _sweep_process(tiny["spec"], str(out), tiny["cache"], "--resume")  # the reference's devices
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert f"recomputing {n_damaged} missing or damaged chunk(s)" in err
    assert sweep_store.read_manifest(str(out))["sessions"][-1]["chunks_todo"] == n_damaged  # those, no more
    assert _rows(str(out)).equals(_rows(tiny["ref"]))


def test_verify_reports_without_changing_and_repair_restores_the_rows(tiny, tmp_path, capsys):
    """Issue 13: `afcjax sweep --verify DIR` reports a folder's health and changes nothing (exit 1 when damaged);
    `--repair` recomputes the damaged chunk from the spec stored in the manifest and deletes a stray chunk file
    that `pyarrow.parquet.read_table(DIR/results)` would have read."""
    import shutil

    out = tmp_path / "verify"
    shutil.copytree(tiny["ref"], out)
    assert cli.main(["sweep", "--verify", str(out)]) == 0
    report = capsys.readouterr().out
    assert "4 of 4 chunk(s) done (complete)" in report and "damaged or missing chunks: none" in report
    assert f"rows: {N_TINY}, duplicate walk_index: 0" in report
    chunk = lambda i: out / sweep_store.RESULTS / f"chunk-{i:06d}.parquet"  # noqa: E731
    _damage(chunk(1), "bit")
    shutil.copy(chunk(0), chunk(7))  # a stray file: not in the manifest, duplicate rows for a plain reader
    files = {p: p.read_bytes() for p in (out / sweep_store.RESULTS).iterdir()}
    assert cli.main(["sweep", "--verify", str(out)]) == 1
    report = capsys.readouterr().out
    assert "damaged or missing chunks: [1]" in report
    assert "no chunk of this sweep (pyarrow.parquet.read_table would read them; --repair deletes" in report
    assert ": 1: 'results/chunk-000007.parquet'" in report
    assert {p: p.read_bytes() for p in (out / sweep_store.RESULTS).iterdir()} == files  # nothing changed
    proc = _cli_process(tiny["cache"], "sweep", "--verify", str(out), "--repair")
    report, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert "deleted 1 chunk file(s)" in report and report.rstrip().endswith("duplicate walk_index: 0")
    assert not chunk(7).exists() and _rows(str(out)).equals(_rows(tiny["ref"]))
    assert len(pq.read_table(str(out / sweep_store.RESULTS))) == N_TINY  # the documented reader agrees
    manifest = sweep_store.read_manifest(str(out))
    del manifest["spec_folder"]  # as written before --repair existed: sorted keys, the axis order may be lost
    sweep_store.write_manifest(str(out), manifest)
    for argv, message in ((["sweep", "--verify", str(out), "--repair"], "written before --repair existed"),
                          (["sweep", "--verify", str(out), "--out", str(out)], "give no SPEC, --out or --resume"),
                          (["sweep", tiny["spec"], "--out", str(out), "--repair"], "--repair goes with --verify"),
                          (["sweep", tiny["spec"]], "a sweep needs SPEC.toml and --out DIR"),
                          (["sweep", "--verify", str(tmp_path / "missing")], "is not a folder")):
        assert cli.main(argv) == 2
        assert message in capsys.readouterr().err


def _files(root, leave_out=None) -> dict:
    """Every file under ``root`` (path -> bytes), those under ``leave_out`` aside."""
    return {p: p.read_bytes() for p in root.rglob("*")
            if p.is_file() and (leave_out is None or leave_out not in p.parents)}


@pytest.mark.parametrize("name, sibling", [("v[1]", "v1"), ("d *?[2] x", "d ab2 x")])
def test_a_folder_named_like_a_pattern_never_touches_its_sibling(tiny, tmp_path, capsys, name, sibling):
    """Issue 37 item 1: `--verify 'DIR[1]' --repair` deleted the chunks of the sibling sweep DIR1: the folder's
    path was globbed. Verify, repair, resume and the no-manifest refusal on a folder whose name holds glob
    characters and spaces change nothing outside it."""
    import shutil

    out, other = tmp_path / name, tmp_path / sibling
    for folder in (out, other):
        shutil.copytree(tiny["ref"], folder)
        (folder / f".{sweep_store.MANIFEST}.tmp-999999").write_bytes(b"{")  # a killed writer's temporary
    results = out / sweep_store.RESULTS
    shutil.copy(results / "chunk-000000.parquet", results / "chunk-000007.parquet")  # a stray copy
    shutil.copy(other / sweep_store.RESULTS / "chunk-000000.parquet", other / sweep_store.RESULTS / "chunk-000009.parquet")
    outside = _files(tmp_path, leave_out=out)
    assert cli.main(["sweep", "--verify", str(out)]) == 1
    report = capsys.readouterr().out
    assert ": 1: 'results/chunk-000007.parquet'" in report and "leftover temporaries: 1" in report
    assert cli.main(["sweep", "--verify", str(out), "--repair"]) == 0
    assert "deleted 1 chunk file(s)" in capsys.readouterr().out and not (results / "chunk-000007.parquet").exists()
    assert cli.main(["sweep", tiny["spec"], "--out", str(out), "--resume"]) == 0  # complete: removes temporaries
    assert not (out / f".{sweep_store.MANIFEST}.tmp-999999").exists()
    assert _rows(str(out)).equals(_rows(tiny["ref"]))
    (out / sweep_store.MANIFEST).unlink()  # a results/ without its manifest, the sibling's intact
    assert cli.main(["sweep", tiny["spec"], "--out", str(out)]) == 2
    assert "holds 4 file(s) under results/" in capsys.readouterr().err
    assert _files(tmp_path, leave_out=out) == outside


def test_stray_files_under_results_are_reported_and_refused(tiny, tmp_path, capsys):
    """Issue 37 item 7: Parquet files under results/ other than its top-level chunk files were not seen:
    pyarrow.parquet.read_table(DIR/results) read twice the rows while --verify said intact."""
    import shutil

    out = tmp_path / "strays"
    shutil.copytree(tiny["ref"], out)
    results = out / sweep_store.RESULTS
    (results / "sub").mkdir()
    shutil.copy(results / "chunk-000000.parquet", results / "sub" / "part.parquet")
    shutil.copy(results / "chunk-000001.parquet", results / "extra.parquet")
    assert len(pq.read_table(str(results))) == N_TINY + 8  # what a plain reader takes for the dataset
    before = _files(out)
    assert cli.main(["sweep", "--verify", str(out)]) == 1
    assert ": 2: 'results/extra.parquet', 'results/sub/part.parquet'" in capsys.readouterr().out
    assert cli.main(["sweep", "--verify", str(out), "--repair"]) == 2
    assert "holds 2 file(s) that no sweep wrote ('results/extra.parquet'" in capsys.readouterr().err
    assert cli.main(["sweep", tiny["spec"], "--out", str(out), "--resume"]) == 2
    assert "holds 2 file(s) that are no chunk of this sweep" in capsys.readouterr().err
    assert _files(out) == before  # refused, nothing changed
    (out / sweep_store.MANIFEST).unlink()
    for chunk in results.glob("chunk-*.parquet"):
        chunk.unlink()
    assert cli.main(["sweep", tiny["spec"], "--out", str(out)]) == 2  # only the strays and no manifest
    assert "holds 2 file(s) under results/ ('results/extra.parquet', 'results/sub/part.parquet') but no manifest" in \
        capsys.readouterr().err


def test_verify_notices_an_edited_spec_or_chunk_list_and_repair_takes_no_chunk_size(tiny, tmp_path, capsys):
    """Issue 37 item 9: --verify called a manifest whose stored spec had been edited "ok" (and --repair would
    have run that spec); a manifest listing 6 completed chunks of 4 was reported as "6 of 4 chunk(s) done";
    `--verify --repair --chunk-size 3` ignored the option."""
    import shutil

    out = tmp_path / "edited"
    shutil.copytree(tiny["ref"], out)
    manifest = sweep_store.read_manifest(str(out))
    assert cli.main(["sweep", "--verify", str(out), "--repair", "--chunk-size", "3"]) == 2
    assert "--chunk-size goes with a run (SPEC --out DIR): --verify --repair keeps the sweep's own" in \
        capsys.readouterr().err
    assert cli.main(["sweep", "--verify", str(out), "--max-walks", "3"]) == 2
    assert "--max-walks goes with a run" in capsys.readouterr().err
    edited = json.loads(json.dumps(manifest))
    edited["spec"]["sweep"]["max_time"] = 5.0  # the hash left as it was
    sweep_store.write_manifest(str(out), edited)
    assert cli.main(["sweep", "--verify", str(out)]) == 1
    assert "stored spec: not the one its spec_hash was computed from (edited since the sweep ran?)" in \
        capsys.readouterr().out
    assert cli.main(["sweep", "--verify", str(out), "--repair"]) == 2
    assert "the spec its manifest stores is not the one its spec_hash was computed from" in capsys.readouterr().err
    for completed, message in (([0, 1, 2, 3, 4, 5], "lists completed chunk(s) [4, 5] outside its plan's chunks 0..3"),
                               ([0, 0, 1], "lists completed chunk(s) [0] more than once")):
        sweep_store.write_manifest(str(out), dict(manifest, completed=completed))
        assert cli.main(["sweep", "--verify", str(out)]) == 1
        report = capsys.readouterr().out
        assert message in report and "6 of 4" not in report


def test_control_characters_in_a_spec_name_are_escaped(tiny, local, tmp_path, capsys):
    """Issue 37 item 9: a spec name's control characters (an escape sequence, a newline) reached the terminal."""
    spec = _write(tmp_path, TINY.replace('name = "tiny"', 'name = "evil\\u001b[2J\\nname"'), "evil.toml")
    assert sweep_spec.load(spec).name == "evil\x1b[2J\nname"
    assert cli.main(["sweep", spec, "--out", str(tmp_path / "evil"), "--chunk-size", "4", "--max-walks", "4"]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and out.startswith("evil\\x1b[2J\\nname: 4 walks in 1 chunks of 4")


def test_resume_of_a_complete_sweep_says_so(tiny, tmp_path, capsys):
    """Issue 17: `--resume` on a finished sweep printed "0.00 walks/s ETA ?"; it now says it is complete and
    runs nothing."""
    import shutil

    out = tmp_path / "complete"
    shutil.copytree(tiny["ref"], out)
    assert cli.main(["sweep", tiny["spec"], "--out", str(out), "--resume"]) == 0
    captured = capsys.readouterr()
    assert "is already complete: 16 walks; nothing to run" in captured.err and "ETA" not in captured.err
    assert "tiny: already complete, 16 walks in 4 chunks" in captured.out
    assert sweep_store.read_manifest(str(out))["sessions"][-1]["chunks_todo"] == 0
    assert _rows(str(out)).equals(_rows(tiny["ref"]))


def test_progress_shows_the_steps_inside_the_running_chunk(tiny, tmp_path, monkeypatch):
    """Issue 17: a sweep of one chunk sat at "0/N ETA ?" until it ended; with ``step_progress`` (``afcjax sweep
    --step-progress``) the line says which chunk runs and how many of its blocks of steps are done (here every
    report is drawn, not one per 15 s); without it, the line moves once per chunk and the walk has no callback."""
    import io

    from afcjax.io.progress import Progress

    detail = Progress.detail
    monkeypatch.setattr(Progress, "detail", lambda self, text, every_s=None: detail(self, text, every_s=0.0))
    log = io.StringIO()
    sweep_run.run_sweep(sweep_spec.load(tiny["spec"]), str(tmp_path / "p"), chunk_size=8, progress=log,
                        engine=sweep_run.LocalEngine(step_progress=True))
    lines = log.getvalue().splitlines()
    assert "(compiling the walk program, then the first chunk)" in lines[1]
    within = [line for line in lines if "blocks of steps" in line]
    assert any(line.startswith("[") and "0/16 walks" in line and "(chunk 1/2: " in line for line in within)
    assert any("8/16 walks" in line and "(chunk 2/2: " in line for line in within)
    assert lines[-1].startswith("[###") and "16/16 walks" in lines[-1] and "blocks" not in lines[-1]
    plain = io.StringIO()
    sweep_run.run_sweep(sweep_spec.load(tiny["spec"]), str(tmp_path / "q"), chunk_size=8, progress=plain)
    assert "blocks of steps" not in plain.getvalue() and "8/16 walks" in plain.getvalue()
    assert sweep_store.read_manifest(str(tmp_path / "q"))["sessions"][-1]["engine"] == {"name": "local",
                                                                                        "step_progress": False}
    assert cli.main(["sweep", tiny["spec"], "--out", str(tmp_path / "r"), "--step-progress", "--engine", "ray"]) == 2


def test_a_damaged_manifest_is_an_error_not_a_traceback(tiny, tmp_path, capsys):
    import shutil

    out = tmp_path / "manifest"
    shutil.copytree(tiny["ref"], out)
    _damage(out / sweep_store.MANIFEST, "truncate")
    assert cli.main(["sweep", tiny["spec"], "--out", str(out), "--resume"]) == 2
    assert "manifest.json' is damaged" in capsys.readouterr().err


def test_map_refuses_one_column_twice_and_warns_on_an_incomplete_sweep(tiny, tmp_path, capsys):
    """Issue 13 item 11: `map --x k --y k` was a traceback; a map of a sweep 15/25 done gave no warning."""
    import json
    import shutil

    png = str(tmp_path / "map.png")
    assert cli.main(["map", tiny["ref"], "--x", "k", "--y", "terrain.stiffness", "--out", png]) == 2
    assert "name the same column" in capsys.readouterr().err
    part = tmp_path / "part"
    shutil.copytree(tiny["ref"], part)
    manifest = json.loads((part / sweep_store.MANIFEST).read_text())
    manifest.update(completed=manifest["completed"][:3], complete=False)
    (part / sweep_store.MANIFEST).write_text(json.dumps(manifest))
    assert cli.main(["map", str(part), "--x", "k", "--y", "c", "--out", png]) == 0
    assert "is not complete (12 of 16 walks)" in capsys.readouterr().err


def test_map_writes_png_and_summary(tiny, tmp_path, capsys):
    png = str(tmp_path / "map.png")
    assert cli.main(["map", tiny["ref"], "--x", "k", "--y", "c", "--facet", "potholes", "--ci", "--out", png]) == 0
    with open(png, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    table = pd.read_csv(str(tmp_path / "map.csv"))
    assert len(table) == 8 and (table["n"] == 2).all()
    assert set(table["p"]) == {0.0, 1.0}
    out = capsys.readouterr().out
    assert "| terrain.args.potholes | terrain.damping | terrain.stiffness | n | successes | p | ci_low | ci_high |" in out
    assert cli.main(["map", tiny["ref"], "--x", "nope", "--y", "c", "--out", png]) == 2


def test_sweep_size_is_limited_before_planning():
    """Issue 13 item 7: a 1e9-walk spec planned silently for minutes and num = 1e9 was a MemoryError."""
    with pytest.raises(SpecError, match=r"num in \[1, 1000000\]"):
        _parse('[[axes]]\n"gait.clearance" = { linspace = [0.01, 0.05], num = 1000000000 }\n')
    with pytest.raises(SpecError, match="more than 1000000"):
        _parse('[[axes]]\n"terrain.args.seed" = { range = [0, 1000000000] }\n')
    big = _parse('[[axes]]\nmode = "product"\n"gait.clearance" = { linspace = [0.01, 0.05], num = 2000 }\n'
                 '"gait.final_com_x" = { linspace = [0.08, 0.11], num = 1000 }\n')
    assert big.n_walks == 2_000_000
    with pytest.raises(SpecError, match="pass --max-walks"):  # refused before building any walk
        sweep_plan.make_plan(big, chunk_size=10)
    assert sweep_plan.make_plan(big, chunk_size=10, max_walks=3).n_walks == 3


@pytest.mark.parametrize("text, message", [
    # issue 13 item 1: one field under two names, in two groups (the rows reported a stiffness not simulated)
    ('[[axes]]\n"terrain.stiffness" = [3e4, 6e4]\n[[axes]]\n"terrain.unit_stiffness" = [1e5, 2e5]\n',
     "the same field as 'terrain.stiffness'"),
    ('[params]\n"terrain.unit_damping" = 5.0\n[[axes]]\n"terrain.damping" = [1.0, 2.0]\n', "already set in params"),
    # issue 13 item 2: a nested table and a dotted key for one path in one group (one axis was dropped)
    ('[[axes]]\n"gait.clearance" = [0.03, 0.04]\ngait = { clearance = [0.05, 0.06] }\n', "given twice"),
])
def test_a_path_is_set_once_under_any_name(text, message):
    with pytest.raises(SpecError, match=re.escape(message)):
        _parse(text)


def _proc_children(parent: int, marker: str) -> list[int]:
    """Live children of ``parent`` whose command line contains ``marker`` (Linux /proc)."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = open(f"/proc/{entry}/stat").read().rsplit(")", 1)[1].split()
            cmdline = open(f"/proc/{entry}/cmdline").read()
        except OSError:
            continue
        if int(stat[1]) == parent and marker in cmdline and stat[0] != "Z":
            found.append(int(entry))
    return found


def _running(pid: int) -> bool:
    try:
        return open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the parent-death signal is a Linux facility")
def test_planning_workers_die_with_a_killed_sweep(tmp_path):
    """Issue 13 item 8: kill -9 of a --jobs 2 sweep during planning left its two workers (400 MB each) running."""
    spec = _write(tmp_path, '[sweep]\nmax_cycles = 2\n[terrain]\nbuilder = "random"\nargs = { seed = 0 }\n'
                            f'[[axes]]\n"terrain.args.seed" = {{ range = [0, {PLANNED_IN_SPANS}] }}\n')
    proc = subprocess.Popen([sys.executable, "-m", "afcjax.cli", "sweep", spec, "--out", str(tmp_path / "out"),
                             "--jobs", "2"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers, deadline = [], time.time() + 120
    while not workers and time.time() < deadline and proc.poll() is None:
        workers = _proc_children(proc.pid, "spawn_main")
        time.sleep(0.1)
    assert workers, "no planning worker was seen"
    proc.kill()
    proc.wait()
    deadline = time.time() + 30
    while any(_running(w) for w in workers) and time.time() < deadline:
        time.sleep(0.1)
    assert not any(_running(w) for w in workers)
