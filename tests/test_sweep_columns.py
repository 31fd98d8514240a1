"""Sweep planning in columns (issue 39 item 1): NumPy's seeded streams side by side, the random grounds of a
million seeds at once, and plans that are the per-walk ``WalkBuilder`` walks stacked, bit for bit and dtype
for dtype (the identity of a sweep's walks, on which ``--resume`` relies). No simulation."""
import contextlib
import os

import jax
import numpy as np
import pytest

from afcjax.paper import generator, scenario
from afcjax.physics.config import float64
from afcjax.physics.terrain import Terrain, ground
from afcjax.sweep import plan as sweep_plan
from afcjax.sweep import spec as sweep_spec
from afcjax.sweep.builder import WalkBuilder
from afcjax.sweep.random_grounds import random_terrains
from afcjax.sweep.seeded_draws import SeededDraws
from afcjax.sweep.spec import SpecError
from afcjax.validation import ParameterError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# 0, word edges (1 and 2 words of 32 bits, the largest sweep seed), and seeds of 3 and 5 words
SEEDS = [0, 1, 2**32 - 1, 2**32, 2**63 - 1, 2**64 - 1, 2**64, 2**140 + 5] + list(range(100, 400))


def _parse(text):
    import tomllib

    return sweep_spec.parse(tomllib.loads(text))


def test_seeded_draws_are_numpys_draw_for_draw():
    draws, rngs = SeededDraws(SEEDS), [np.random.default_rng(s) for s in SEEDS]
    pick = np.random.default_rng(39)
    for _ in range(60):  # 32-bit and 64-bit draws interleaved, each stream drawing when active
        active = pick.uniform(size=len(SEEDS)) < 0.7
        kind = pick.integers(0, 3)
        if kind == 0:
            low = pick.integers(0, 5, len(SEEDS))
            high = low + pick.integers(1, 40, len(SEEDS))  # high - low = 1 draws nothing
            got = draws.integers(low, high, active)
            expected = [r.integers(a, b) if on else 0 for r, a, b, on in zip(rngs, low, high, active)]
        elif kind == 1:
            got = draws.uniform(0.19, 0.25, active)
            expected = [r.uniform(0.19, 0.25) if on else np.nan for r, on in zip(rngs, active)]
        else:  # about one draw in two rejected by Lemire's method
            got = draws.integers(0, 2**31 + 1, active)
            expected = [r.integers(0, 2**31 + 1) if on else 0 for r, on in zip(rngs, active)]
        np.testing.assert_array_equal(got, np.array(expected))
    with pytest.raises(ParameterError, match="2\\^32 values or more"):
        draws.integers(0, 2**33, np.ones(len(SEEDS), bool))


@pytest.mark.parametrize("dist, placement", [
    (generator.TerrainDistribution(), scenario.Placement()),
    (generator.MONTE_CARLO, scenario.Placement(anchor="takeoff", margin=0.02)),
    (generator.TerrainDistribution(n_units=(1, 1), n_potholes=(0, 0)), scenario.Placement()),
    (generator.TerrainDistribution(n_units=(3, 3), unit_length=(2, 2), n_potholes=(2, 2)), scenario.Placement()),
])
@pytest.mark.parametrize("x64", [False, True])
def test_random_terrains_are_random_scenarios_stacked(dist, placement, x64):
    seeds = SEEDS[:6] + list(range(1000, 1200))
    with float64() if x64 else contextlib.nullcontext():
        batch = random_terrains(seeds, dist, placement)
        each = [generator.random_scenario(s, dist, placement=placement).terrain for s in seeds]
        expected = jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *each)
    assert jax.tree.structure(batch) == jax.tree.structure(expected)
    for name, a, b in zip(Terrain.__dataclass_fields__, jax.tree.leaves(batch), jax.tree.leaves(expected)):
        assert a.dtype == b.dtype and np.array_equal(a, b), name


def _stacked_walks(spec, walks):
    """The walks one at a time through ``WalkBuilder``, stacked: what planning built before it used columns."""
    build = WalkBuilder(spec)
    trees = [build(spec.point(i)) for i in walks]
    assert len({policy for policy, _ in trees}) == 1
    return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *[p for _, p in trees])


RANDOM_WITH_LEAVES = """
[controller]
name = "strategy"
params = { afc = { desired_speed = 0.45 } }
[terrain]
builder = "random"
args = { seed = 0, width = [0.19, 0.23] }
[params]
strategy = "both"
"terrain.friction" = 0.7
[[axes]]
"terrain.args.seed" = [5, 2, 5, 2000000000000]
[[axes]]
"terrain.stiffness" = [3e4, 2e5]
"policy.afc.desired_speed" = [0.4, 0.5]
"""


@pytest.mark.parametrize("name", ["fig5.toml", "fig6.toml", "montecarlo-params.toml", "montecarlo-terrains.toml",
                                  "table3x4-strategies.toml", "tables5-9.toml", "terrain-file-example.toml",
                                  "random with leaves", "random with leaves, float64"])
def test_plans_are_the_per_walk_walks_stacked(name, monkeypatch):
    if name.startswith("random"):
        x64 = name.endswith("float64")
        spec = _parse(RANDOM_WITH_LEAVES + ('[sweep]\nprecision = "float64"\n' if x64 else ""))
    else:
        x64, spec = False, sweep_spec.load(os.path.join(ROOT, "sweeps", name))
    monkeypatch.setattr(sweep_plan, "PLAN_SPAN", 24)  # several spans, joined
    with float64() if x64 else contextlib.nullcontext():
        plan = sweep_plan.make_plan(spec, chunk_size=16, max_walks=60)
        assert sorted(w for c in plan.chunks for w in c.walks) == list(range(plan.n_walks))
        for chunk in plan.chunks:
            expected, got = _stacked_walks(spec, chunk.walks), plan.batches[chunk.index]
            assert jax.tree.structure(got) == jax.tree.structure(expected)
            for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(expected)):
                assert a.dtype == b.dtype and np.array_equal(a, b)
            assert plan.policies[chunk.group] == WalkBuilder(spec)(spec.point(chunk.walks[0]))[0]


def test_leaves_the_same_for_every_walk_take_no_memory_per_walk(monkeypatch):
    monkeypatch.setattr(sweep_plan, "PLAN_SPAN", 8)
    spec = sweep_spec.load(os.path.join(ROOT, "sweeps", "montecarlo-terrains.toml"))
    batch = sweep_plan.make_plan(spec, chunk_size=32, max_walks=32).batches[0]
    assert batch.robot.hip_mass.strides == (0,) and batch.policy.afc.desired_speed.strides == (0,)
    assert batch.terrain.unit_stiffness.strides[0] != 0


def test_column_errors_name_the_walk():
    text = '[terrain]\nbuilder = "random"\nargs = { seed = 0 }\n[[axes]]\n"terrain.args.seed" = [3, 4, -1]\n'
    with pytest.raises(SpecError, match=r"walk 2 \(terrain.args.seed = -1\): terrain builder 'random': seed must be a "
                                        r"non-negative integer; got -1"):
        sweep_plan.make_plan(_parse(text), chunk_size=4)
    text = text.replace("[3, 4, -1]", "[3, 4]").replace("seed = 0", "seed = 0, widths = [0.2, 0.3]")
    with pytest.raises(SpecError, match="terrain builder 'random': unknown TerrainDistribution field"):
        sweep_plan.make_plan(_parse(text), chunk_size=4)


def test_a_builder_registered_again_loses_its_column_form(monkeypatch):
    from afcjax.sweep import registry

    monkeypatch.setattr(registry, "TERRAIN_BUILDERS", dict(registry.TERRAIN_BUILDERS))
    monkeypatch.setattr(registry, "COLUMN_BUILDERS", dict(registry.COLUMN_BUILDERS))
    registry.register_terrain("random", lambda seed: registry.flat(1e4 + seed, 10.0))
    text = '[terrain]\nbuilder = "random"\nargs = { seed = 0 }\n[[axes]]\n"terrain.args.seed" = [3, 4]\n'
    plan = sweep_plan.make_plan(_parse(text), chunk_size=4)
    assert plan.batches[0].terrain.unit_stiffness[:, 0].tolist() == [1e4 + 3, 1e4 + 4]


def test_validation_names_the_first_failing_walk_of_many():
    text = ('[terrain]\nbuilder = "random"\nargs = { seed = 0 }\n[[axes]]\n"terrain.args.seed" = { range = [0, 300] }\n'
            '[[axes]]\n"gait.final_com_x" = [0.09, 0.2]\n')  # x_f beyond L_S = 0.18 m: every odd walk
    with pytest.raises(SpecError, match=r"walk 1 \(terrain.args.seed = 0, gait.final_com_x = 0.2\): gait.final_com_x"):
        sweep_plan.make_plan(_parse(text), chunk_size=64)


def test_terrain_validate_checks_every_walk_of_a_batch():
    one = ground([0.0], [1e5], [10.0], potholes=[(1.0, 0.2), (2.0, 0.2)])
    batch = jax.tree.map(lambda x: np.stack([np.asarray(x)] * 3), one)
    batch.validate()
    start = np.array(batch.pothole_start)
    start[2, 1] = 1.1  # walk 2: [1.0, 1.2) and [1.1, 2.2)
    with pytest.raises(ParameterError, match=r"overlap: intervals \[\(1.0, 1.2\d*\), \(1.1\d*, 2.2\d*\)\]"):
        batch.replace(pothole_start=start).validate()
    end = np.array(batch.pothole_end)
    end[1, 0] = 1.0
    with pytest.raises(ParameterError, match="positive width"):
        batch.replace(pothole_end=end).validate()


def test_checks_that_can_fail_run_before_planning(tmp_path, monkeypatch):
    """Issue 39 item 5: without afcjax's package metadata (the tree on PYTHONPATH) a sweep planned for minutes and
    then stopped with PackageNotFoundError. The package metadata and the device are found before planning; a
    failure is a sentence and leaves no folder."""
    import importlib.metadata
    import io

    from afcjax.sweep import run as sweep_run

    version = importlib.metadata.version

    def without_afcjax(name):
        if name == "afcjax":
            raise importlib.metadata.PackageNotFoundError(name)
        return version(name)

    monkeypatch.setattr(sweep_run, "make_plan", lambda *args, **kwargs: pytest.fail("planned before the checks"))
    spec = sweep_spec.load(os.path.join(ROOT, "sweeps", "montecarlo-terrains.toml"))
    out = tmp_path / "out"
    monkeypatch.setattr(importlib.metadata, "version", without_afcjax)
    with pytest.raises(ParameterError, match="afcjax has no package metadata here .* pip install -e"):
        sweep_run.run_sweep(spec, str(out), max_walks=8, progress=io.StringIO())
    monkeypatch.setattr(importlib.metadata, "version", version)

    def no_device():
        raise RuntimeError("Unknown backend: 'cuda' requested, but no platforms that are instances of cuda are present")

    monkeypatch.setattr(jax, "local_devices", no_device)
    with pytest.raises(ParameterError, match="JAX cannot start a device here .*check JAX_PLATFORMS"):
        sweep_run.run_sweep(spec, str(out), max_walks=8, progress=io.StringIO())
    assert not out.exists()
