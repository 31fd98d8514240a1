"""Terrain files (afcjax.paper.terrain_file): the presets round trip in TOML and JSON, bad files name the entry,
the sweep builder ``file`` and ``afcjax walk --terrain FILE`` (one 2-cycle walk)."""
import json
import os
import re
import textwrap
import tomllib

import jax
import numpy as np
import pytest

from afcjax.cli import main
from afcjax.paper import scenario
from afcjax.paper import terrain_file as tf
from afcjax.sweep import registry as sweep_registry
from afcjax.sweep import plan as sweep_plan
from afcjax.sweep import spec as sweep_spec
from afcjax.sweep.builder import WalkBuilder
from afcjax.validation import ParameterError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TERRAINS = os.path.join(ROOT, "sweeps", "terrains")
PRESETS = scenario.list_presets()


def _same(a, b) -> bool:
    """Equal trees: same structure, every leaf of the same dtype and value."""
    la, ta = jax.tree_util.tree_flatten(a)
    lb, tb = jax.tree_util.tree_flatten(b)
    return ta == tb and all(
        np.asarray(x).dtype == np.asarray(y).dtype and np.array_equal(np.asarray(x), np.asarray(y))
        for x, y in zip(la, lb)
    )


def _write(tmp_path, text, name="t.toml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


# --- the presets as files ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", PRESETS)
def test_shipped_files_are_the_presets(name):
    path = os.path.join(TERRAINS, f"{name}.toml")
    with open(path, "rb") as f:
        assert tomllib.load(f) == tf.preset_data(name)  # the file is what preset_data writes, value for value
    assert _same(tf.load_scenario(path), scenario.preset(name, damping_unit="printed"))
    takeoff = scenario.Placement(anchor="takeoff")
    assert _same(tf.load_scenario(path, placement=takeoff).terrain, scenario.preset(name, placement=takeoff).terrain)


@pytest.mark.parametrize("name", PRESETS)
def test_json_and_toml_round_trip(name, tmp_path):
    data = tf.preset_data(name)
    assert tomllib.loads(tf.to_toml(data)) == data  # floats read back exactly
    js = _write(tmp_path, json.dumps(data, indent=1), "t.json")
    toml = _write(tmp_path, tf.to_toml(data), "t.toml")
    expected = scenario.preset(name)
    assert _same(tf.load_scenario(js), expected) and _same(tf.load_scenario(toml), expected)
    assert _same(tf.parse_scenario(data, "dict"), expected)


def test_optional_keys_padding_and_friction(tmp_path):
    units = "".join(f"[[units]]\nstart_step = {j}\nstiffness = {1e4 * (j + 1)}\ndamping = 50.0\n" for j in range(20))
    s = tf.load_scenario(_write(tmp_path, 'description = "20 units"\nfriction = 0.5\n' + units))
    t = s.terrain
    assert t.n_units == 20 and t.n_potholes == scenario.N_POTHOLES and int(s.stop) == -1
    assert float(t.friction) == 0.5 and float(t.unit_stiffness[19]) == 2e5
    plain = tf.load_scenario(_write(tmp_path, GOOD_UNITS, "plain.toml"), friction=0.3)
    assert plain.terrain.n_units == scenario.N_UNITS and float(plain.terrain.friction) == pytest.approx(0.3)
    assert not np.any(np.asarray(plain.terrain.pothole_start) < 1e8)  # no potholes: padding only


# --- bad files -----------------------------------------------------------------------------------------

UNIT = "[[units]]\nstart_step = {s}\nstiffness = {k}\ndamping = {c}\n"
GOOD_UNITS = UNIT.format(s=1, k=3e4, c=200.0) + UNIT.format(s=5, k=4.7e5, c=100.0)
HOLE = "[[potholes]]\nstep = {p}\nwidth = {w}\n"


@pytest.mark.parametrize(
    "text, match",
    [
        (GOOD_UNITS + UNIT.format(s=8, k=1e5, c=1.0) + UNIT.format(s=9, k=-5, c=1.0),
         r"units\[3\]\.stiffness must be in \(0, 1e\+09\] N/m; got -5"),
        (GOOD_UNITS + HOLE.format(p=6, w=0.2) + HOLE.format(p=12, w=0.2) + "[[potholes]]\nstep = 20\n",
         r"potholes\[2\]: missing key 'width'"),
        ("stopp = 30\n" + GOOD_UNITS, r"unknown key 'stopp'; known: description, stop, friction, units, potholes"),
        (GOOD_UNITS + "[[units]]\nstart_step = 9\nstifness = 3e4\ndamping = 1.0\n",
         r"units\[2\]: unknown key 'stifness'; known: start_step, stiffness, damping"),
        (GOOD_UNITS + UNIT.format(s=9, k=3e4, c="nan"), r"units\[2\]\.damping must be finite"),
        (GOOD_UNITS + HOLE.format(p=6, w="inf"), r"potholes\[0\]\.width must be finite"),
        (GOOD_UNITS + UNIT.format(s=3, k=3e4, c=1.0),
         r"units\[2\]\.start_step = 3 must be greater than units\[1\]\.start_step = 5 \(start steps strictly ascending\)"),
        (GOOD_UNITS + HOLE.format(p=6, w=0.2) + HOLE.format(p=7, w=0.2),
         r"potholes\[0\] \(step 6, width 0.2 m\) and potholes\[1\] \(step 7, width 0.2 m\) overlap or leave less"),
        (GOOD_UNITS + HOLE.format(p=14, w=0.2) + HOLE.format(p=1, w=0.2),
         r"potholes\[1\]\.step must be an integer in \[2, 1000000\] \(steps 0 and 1 start the walk\); got 1"),
        (GOOD_UNITS + HOLE.format(p=6, w=0.4), r"potholes\[0\] \(step 6, width 0.4 m\): width must be in \(0, 0.342\] m"),
        (GOOD_UNITS + HOLE.format(p=6, w=0.34), r"potholes\[0\] \(step 6, width 0.34 m\): with anchor 'landing'"),
        (GOOD_UNITS + UNIT.format(s=7.5, k=3e4, c=1.0), r"units\[2\]\.start_step must be an integer in \[0, 1000000\] .*got 7.5"),
        (GOOD_UNITS + UNIT.format(s=7, k='"3e4"', c=1.0), r"units\[2\]\.stiffness must be a number in N/m; got '3e4'"),
        (GOOD_UNITS + UNIT.format(s=7, k=3e4, c=-1.0), r"units\[2\]\.damping must be in \[0, 1e\+08\] N\*s/m; got -1"),
        ("stop = 37\n" + HOLE.format(p=6, w=0.2), r"missing key 'units'"),
        ("units = []\n", r"units must be a non-empty list"),
        ("units = [3]\n", r"units\[0\] must be a table \{start_step, stiffness, damping\}; got 3"),
        ("stop = 0\n" + GOOD_UNITS, r"stop must be an integer in \[1, 1000000\]"),
        ("stop = 10000000000\n" + GOOD_UNITS, r"stop must be an integer in \[1, 1000000\]"),
        ("friction = -0.1\n" + GOOD_UNITS, r"friction must be in \[0, 10\]; got -0.1"),
        ("description = 3\n" + GOOD_UNITS, r"description must be a string"),
        ("stop = 37\n[[units]\nstart_step = 1\n", r"is not valid TOML: .*line 2"),
    ],
)
def test_bad_toml_files_name_the_file_and_entry(text, match, tmp_path):
    path = _write(tmp_path, text)
    with pytest.raises(ParameterError, match=r"^terrain file .*t\.toml[: ].*" + match):
        tf.load_scenario(path)


@pytest.mark.parametrize(
    "text, match",
    [
        ('{"units": [{"start_step": 1, "stiffness": 3e4, "damping": NaN}]}', r"units\[0\]\.damping must be finite"),
        ('{"units": [{"start_step": 1, "stiffness": 3e4, "damping": 1}],\n "potholes": [{"step": 6 "width": 0.2}]}',
         r"is not valid JSON: Expecting ',' delimiter \(at line 2, column"),
        ("[1, 2]", r"the top level must be a JSON object; got list"),
        ('{"units": [{"start_step": 1, "stiffness": null, "damping": 1}]}', r"units\[0\]\.stiffness must be a number"),
        ('{"units": [{"start_step": true, "stiffness": 3e4, "damping": 1}]}', r"units\[0\]\.start_step must be an integer"),
        # issue 37 item 9: JSON keeps the last of two equal keys; the file is refused instead, naming the key
        ('{"units": [{"start_step": 1, "stiffness": 3e4, "stiffness": 6e4, "damping": 1}]}',
         r"key 'stiffness' appears twice in one object \(30000.0 and 60000.0\)"),
        ('{"stop": 5,\n "units": [{"start_step": 1, "stiffness": 3e4, "damping": 1}],\n "stop": 9}',
         r"key 'stop' appears twice in one object \(5 and 9\)"),
    ],
)
def test_bad_json_files_name_the_file_and_entry(text, match, tmp_path):
    with pytest.raises(ParameterError, match=r"^terrain file .*t\.json[: ].*" + match):
        tf.load_scenario(_write(tmp_path, text, "t.json"))


def test_bad_paths_and_friction_given_twice(tmp_path):
    with pytest.raises(ParameterError, match=r"unknown extension '\.yaml'; a terrain file is \.toml or \.json"):
        tf.load_scenario(_write(tmp_path, GOOD_UNITS, "t.yaml"))
    with pytest.raises(ParameterError, match=r"terrain file .*missing\.toml does not exist \(relative paths"):
        tf.load_scenario(str(tmp_path / "missing.toml"))
    path = _write(tmp_path, "friction = 0.5\n" + GOOD_UNITS)
    with pytest.raises(ParameterError, match=r"friction is set in the file \(0.5\) and given again"):
        tf.load_scenario(path, friction=0.8)
    with pytest.raises(ParameterError, match=r"^terrain file .*: terrain n_units = 1 is smaller than the 2 units"):
        tf.load_scenario(path, n_units=1)  # build_scenario's own checks get the file prefix too
    with pytest.raises(ParameterError, match=r"^dict: potholes\[0\]: missing key 'step'"):
        tf.parse_scenario({"units": [{"start_step": 1, "stiffness": 1e4, "damping": 1.0}], "potholes": [{"width": 0.2}]},
                          "dict")


# --- sweeps ------------------------------------------------------------------------------------------


def test_sweep_builder_reads_paths_from_the_spec_folder(tmp_path, monkeypatch):
    (tmp_path / "specs" / "grounds").mkdir(parents=True)
    (tmp_path / "specs" / "grounds" / "g.json").write_text(json.dumps(tf.preset_data("table5-8-9")))
    spec_text = ('[terrain]\nbuilder = "file"\nargs = { path = "grounds/g.json" }\n'
                 '[[axes]]\n"terrain.args.anchor" = ["landing", "takeoff"]\n')
    spec_path = _write(tmp_path / "specs", spec_text, "spec.toml")
    monkeypatch.chdir(tmp_path)  # not the spec's folder
    spec = sweep_spec.load(spec_path)
    build = WalkBuilder(spec)
    for i, anchor in enumerate(("landing", "takeoff")):
        _, params = build(spec.point(i))
        expected = scenario.preset("table5-8-9", placement=scenario.Placement(anchor=anchor)).terrain
        assert _same(params.terrain, expected)
    # a spec parsed from a dict has no folder: relative paths are read from the current directory
    monkeypatch.chdir(tmp_path / "specs")
    _, params = WalkBuilder(sweep_spec.parse(tomllib.loads(spec_text)))(spec.point(0))
    assert _same(params.terrain, scenario.preset("table5-8-9").terrain)
    assert sweep_registry.resolve_paths("file", {"path": "/abs.toml"}, "/x") == {"path": "/abs.toml"}
    bad = _write(tmp_path / "specs", spec_text.replace("g.json", "nope.json"), "bad.toml")
    with pytest.raises(sweep_spec.SpecError, match=r"terrain builder 'file': terrain file .*nope\.json does not exist"):
        sweep_plan.make_plan(sweep_spec.load(bad), chunk_size=2)


def test_shipped_example_spec_plans_the_preset_walks():
    spec = sweep_spec.load(os.path.join(ROOT, "sweeps", "terrain-file-example.toml"))
    plan = sweep_plan.make_plan(spec, chunk_size=4)
    assert spec.n_walks == 4 and plan.n_groups == 1
    build = WalkBuilder(spec)
    for i in range(spec.n_walks):
        point = spec.point(i)
        name = os.path.splitext(os.path.basename(point["terrain.args.path"]))[0]
        anchor = "landing" if point["strategy"] == "both" else "takeoff"
        _, params = build(point)
        assert _same(params.terrain, scenario.preset(name, placement=scenario.Placement(anchor=anchor)).terrain)


# --- command line ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--terrain", "no-such-file.toml"], r"--terrain must be flat, a preset \(table5-6-7, table5-6-9, table5-8-7, table5-8-9\) or a terrain "
                                             r"file .*not a preset, and no such file exists"),
        (["--terrain", "table9"], r"no such file exists"),
        (["--terrain", "{file}", "--pothole", "0.2@6"], r"--pothole cannot be added to --terrain .* \(the file lists"),
        (["--terrain", "{file}", "--friction", "0.7"],
         r"friction is set in the file \(0.5\) and given again \(0.7, e.g. by --friction\)"),
    ],
)
def test_cli_bad_terrain_exits_2(argv, match, tmp_path, capsys):
    path = _write(tmp_path, "friction = 0.5\n" + GOOD_UNITS)
    assert main(["walk"] + [path if a == "{file}" else a for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("afcjax walk: error: ") and re.search(match, err), err


def test_cli_walks_a_terrain_file(tmp_path, capsys):
    path = _write(tmp_path, json.dumps(tf.preset_data("table5-6-7")), "t.json")
    assert main(["walk", "--terrain", path, "--cycles", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["summary"]["status"] == "completed" and out["summary"]["cycles"] == 2


def test_documented_examples_load():
    with open(os.path.join(ROOT, "docs", "terrain-files.md")) as f:
        doc = f.read()
    toml_text = re.search(r"```toml\n(description.*?)```", doc, re.S).group(1)
    json_text = re.search(r"```json\n(.*?)```", doc, re.S).group(1)
    docstring = tf.__doc__.split("::\n\n", 1)[1].split("\n\nEntries", 1)[0]
    a = tf.parse_scenario(tomllib.loads(toml_text), "toml")
    assert _same(a, tf.parse_scenario(json.loads(json_text), "json"))
    assert _same(a, tf.parse_scenario(tomllib.loads(textwrap.dedent(docstring)), "docstring"))
    assert a.terrain.unit_start[:2].tolist() == [1, 8] and int(a.pothole_step[0]) == 6 and int(a.stop) == 20
