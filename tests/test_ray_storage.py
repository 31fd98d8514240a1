"""Sweep folders on a filesystem URI, the shared storage a Ray driver writes to (issue 18 item 3).

In-process, engine local, on fsspec's ``memory://`` filesystem through ``pyarrow.fs.PyFileSystem``: a
non-local pyarrow filesystem, so every file goes through ``afcjax.sweep.folder.RemoteFolder`` (whole-file
writes, no rename, the lock object). The reference is the same spec run into a local folder in this process.

JIT budget: test_sweep's tiny spec at chunk 8 on this process's devices (one program).
"""
import io
import json
import socket
import uuid

import fsspec
import pandas as pd
import pytest

from afcjax import cli
from afcjax.sweep import folder as sweep_folder
from afcjax.sweep import run as sweep_run
from afcjax.sweep import spec as sweep_spec
from afcjax.sweep import store as sweep_store
from test_sweep import TINY

CHUNK = 8


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny spec, its file, and its rows run into a local folder."""
    root = tmp_path_factory.mktemp("storage")
    path = root / "spec.toml"
    path.write_text(TINY)
    spec = sweep_spec.load(str(path))
    ref = str(root / "ref")
    sweep_run.run_sweep(spec, ref, chunk_size=CHUNK, progress=io.StringIO())
    return {"spec": spec, "path": str(path), "ref": sweep_store.read_results(ref).to_pandas()}


@pytest.fixture
def uri():
    """A fresh folder URI on fsspec's in-memory filesystem, removed after the test."""
    name = f"afcjax-test/{uuid.uuid4().hex}"
    yield f"memory://{name}/sweep"
    fsspec.filesystem("memory").rm(f"/{name}", recursive=True)


def _memory_files(uri) -> dict[str, bytes]:
    fs, path = fsspec.core.url_to_fs(uri)
    return {p[len(path) + 1:]: fs.cat_file(p) for p in fs.find(path)}


def test_a_sweep_on_a_uri_has_the_local_rows_and_survives_a_lost_chunk(tiny, uri):
    assert not sweep_folder.folder(uri).local
    manifest = sweep_run.run_sweep(tiny["spec"], uri, chunk_size=CHUNK, progress=io.StringIO())
    assert manifest["complete"] and manifest["completed"] == [0, 1]
    assert sorted(_memory_files(uri)) == ["manifest.json", "results/chunk-000000.parquet",
                                          "results/chunk-000001.parquet"]  # no lock left, no temporaries
    pd.testing.assert_frame_equal(sweep_store.read_results(uri).to_pandas(), tiny["ref"])
    # as if killed after chunk 0: chunk 1's file and record gone; --resume recomputes exactly it
    manifest.update(completed=[0], complete=False)
    sweep_store.write_manifest(uri, manifest)
    sweep_folder.folder(uri).delete("results/chunk-000001.parquet")
    resumed = sweep_run.run_sweep(tiny["spec"], uri, resume=True, progress=io.StringIO())
    assert resumed["sessions"][-1]["chunks_todo"] == 1 and resumed["complete"]
    pd.testing.assert_frame_equal(sweep_store.read_results(uri).to_pandas(), tiny["ref"])


def test_verify_and_repair_on_a_uri(tiny, uri, capsys):
    sweep_run.run_sweep(tiny["spec"], uri, chunk_size=CHUNK, progress=io.StringIO())
    where = sweep_folder.folder(uri)
    data = bytearray(where.read("results/chunk-000001.parquet"))
    data[len(data) // 2] ^= 0x10
    where.write("results/chunk-000001.parquet", bytes(data))
    where.write("results/chunk-000007.parquet", where.read("results/chunk-000000.parquet"))  # a stray copy
    assert cli.main(["sweep", "--verify", uri]) == 1
    report = capsys.readouterr().out
    assert "damaged or missing chunks: [1]" in report and ": 1: 'results/chunk-000007.parquet'" in report
    assert cli.main(["sweep", "--verify", uri, "--repair"]) == 0
    assert "deleted 1 chunk file(s)" in capsys.readouterr().out
    assert not where.exists("results/chunk-000007.parquet")
    pd.testing.assert_frame_equal(sweep_store.read_results(uri).to_pandas(), tiny["ref"])


def test_the_lock_object_names_its_holder_and_a_dead_local_one_is_taken_over(tiny, uri, capsys):
    sweep_run.run_sweep(tiny["spec"], uri, chunk_size=CHUNK, progress=io.StringIO())
    where = sweep_folder.folder(uri)
    other = {"host": socket.gethostname() + "-elsewhere", "pid": 4242, "since": "2026-12-15 10:00:00 UTC"}
    where.write(sweep_store.LOCK, json.dumps(other).encode())
    assert cli.main(["sweep", tiny["path"], "--out", uri, "--resume"]) == 2
    err = capsys.readouterr().err
    assert f"in use by a running sweep (pid 4242 on host {other['host']} since 2026-12-15 10:00:00 UTC" in err
    assert f"if that sweep is gone, delete '{uri}/.lock'" in err
    assert sweep_store.verify(uri).lock.startswith("pid 4242 on host")
    dead = {"host": socket.gethostname(), "pid": 2**22 + 1, "since": "?"}  # above Linux's pid_max: never alive
    where.write(sweep_store.LOCK, json.dumps(dead).encode())
    assert sweep_store.verify(uri).lock is None
    assert cli.main(["sweep", tiny["path"], "--out", uri, "--resume"]) == 0  # stale: taken over
    assert not where.exists(sweep_store.LOCK)


def test_create_makes_a_file_only_where_none_exists(uri):
    where = sweep_folder.folder(uri)
    where.makedirs()
    assert where.create("x", b"first") and not where.create("x", b"second")
    assert where.read("x") == b"first"


@pytest.mark.parametrize("out, message", [
    ("nosuch://bucket/sweep", "--out 'nosuch://bucket/sweep': no filesystem for it (Protocol not known: nosuch)"),
])
def test_an_unknown_uri_is_refused_before_any_work(tiny, out, message, capsys):
    assert cli.main(["sweep", tiny["path"], "--out", out]) == 2
    assert message in capsys.readouterr().err


def test_fsspec_stays_optional(tiny, monkeypatch, capsys):
    monkeypatch.setitem(__import__("sys").modules, "fsspec", None)
    sweep_folder.folder.cache_clear()
    assert cli.main(["sweep", tiny["path"], "--out", "memory://afcjax-test/no-fsspec"]) == 2
    assert "pyarrow does not know this scheme and fsspec (which may) is not installed" in capsys.readouterr().err
    sweep_folder.folder.cache_clear()


def test_a_file_uri_is_a_local_folder(tiny, tmp_path):
    out = tmp_path / "via-uri"
    assert sweep_folder.folder(f"file://{out}").local
    sweep_run.run_sweep(tiny["spec"], f"file://{out}", chunk_size=CHUNK, progress=io.StringIO())
    pd.testing.assert_frame_equal(sweep_store.read_results(str(out)).to_pandas(), tiny["ref"])
