"""`afcjax sweep --engine ray` on a real Ray cluster started as a multi-node one is (issue 18).

The module's cluster: a head without CPUs and two worker nodes of one CPU each, every one a separate
`ray start` on 127.0.0.1 in its own process group (teardown kills those groups, and nothing else, even when a
test fails). The reference is a single-process run with one CPU device (`afcjax --cpu-devices 1 sweep`), the
device count of a one-CPU task, so rows must agree bit for bit. The reference and the workers share one JAX
persistent compilation cache: a worker process started after the first (a retry, another test's run) loads
the workers' program instead of compiling it.

JIT budget: the 200-walk program (16 walks on 1 device) twice, with progress callbacks by the reference
and without by the workers (tasks report no progress), compiled once each and shared through the cache; the
float64 test's program once each in the same way.
"""
import contextlib
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from afcjax import cli
from afcjax.sweep import store as sweep_store
from test_sweep import TINY

pytestmark = pytest.mark.xdist_group("ray-cluster")  # one cluster per run with --dist loadgroup

# test_sweep's tiny spec (3 cycles; walks with a pothole fall in the third) over a 5 x 5 x 4 product
SPEC = TINY.split("[[axes]]\nmode")[0].replace('name = "tiny"', 'name = "ray200"') + """[[axes]]
mode = "product"
"terrain.stiffness" = [3e4, 6e4, 12e4, 24e4, 48e4]
"terrain.damping" = [200.0, 800.0, 3200.0, 12800.0, 51200.0]
"gait.final_com_x" = [0.09, 0.10, 0.105, 0.11]
"""
N_WALKS = 200
CHUNK = 16  # 13 chunks: several per worker
N_CHUNKS = -(-N_WALKS // CHUNK)
TIMEOUT = 600  # s for one sweep process on a loaded 2-core machine (a run takes about 30 s)
TASK_TITLE = "ray::_run_task"  # the process title Ray gives a worker while it runs a chunk


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ray_start(env, groups, *args):
    """`ray start ARGS` in a process group of its own (the daemons it leaves stay in it); the group joins
    ``groups`` before the start can fail, so teardown kills what it left."""
    ray = os.path.join(os.path.dirname(sys.executable), "ray")
    proc = subprocess.Popen([ray, "start", "--disable-usage-stats", "--object-store-memory=100000000", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    groups.append(proc.pid)
    out, _ = proc.communicate(timeout=180)
    assert proc.returncode == 0, out


def _cluster_processes(groups, known=()) -> set[int]:
    """Live processes of the cluster: those in the ``ray start`` process groups and their descendants (Ray's
    workers run in process groups of their own, as children of a node's raylet), and descendants of ``known``."""
    parents, roots = {}, set(known)
    for entry in filter(str.isdigit, os.listdir("/proc")):
        try:
            fields = open(f"/proc/{entry}/stat").read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] != "Z":
            parents[int(entry)] = int(fields[1])
            if int(fields[2]) in groups:
                roots.add(int(entry))
    found = set()
    while roots:
        found |= roots
        roots = {pid for pid, parent in parents.items() if parent in roots} - found
    return found & set(parents)


def _kill_cluster(groups) -> None:
    """SIGKILL every process of the cluster (and nothing else): stop them first, until no new one appears, so
    that no raylet starts a worker while its tree is collected."""
    stopped: set[int] = set()
    while new := _cluster_processes(groups, stopped) - stopped:
        for pid in new:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGSTOP)
        stopped |= new
    for pid in stopped:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A head (no CPUs) and two one-CPU worker nodes, the spec, and the reference run's folder."""
    root = tmp_path_factory.mktemp("ray")
    short = tempfile.mkdtemp(prefix="afr")  # Ray's socket paths must stay under 107 characters
    token = os.path.join(short, "token")
    with open(token, "w") as f:
        f.write(secrets.token_hex(32))  # this cluster's token (Ray's token authentication), not ~/.ray's
    env = dict(os.environ, RAY_AUTH_TOKEN_PATH=token, JAX_COMPILATION_CACHE_DIR=str(root / "jax-cache"),
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
               RAY_worker_niceness="0")  # workers as the driver's peers (docs/scale-out.md section 1)
    env.pop("XLA_FLAGS", None)
    spec = root / "spec.toml"
    spec.write_text(SPEC)
    ref = str(root / "ref")
    reference = subprocess.Popen([sys.executable, "-m", "afcjax.cli", "--cpu-devices", "1", "sweep", str(spec),
                                  "--out", ref, "--chunk-size", str(CHUNK)], env=env, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True)
    port, groups, drivers = _free_port(), [], []
    try:
        _ray_start(env, groups, "--head", f"--port={port}", "--node-ip-address=127.0.0.1", "--num-cpus=0",
                   "--include-dashboard=false", f"--temp-dir={short}")
        for _ in range(2):
            _ray_start(env, groups, f"--address=127.0.0.1:{port}", "--node-ip-address=127.0.0.1", "--num-cpus=1")
        _, err = reference.communicate(timeout=TIMEOUT)
        assert reference.returncode == 0, err
        yield {"root": root, "spec": str(spec), "env": env, "address": f"127.0.0.1:{port}", "groups": groups,
               "drivers": drivers, "ref": sweep_store.read_results(ref).to_pandas()}
    finally:
        for proc in [reference, *drivers]:  # a test that failed may leave its sweep running
            proc.kill()
            proc.wait()
        _kill_cluster(groups)
        shutil.rmtree(short, ignore_errors=True)


def _ray_sweep(cluster, out, *extra, spec=None, chunk=CHUNK):
    """`afcjax sweep SPEC --out OUT --engine ray --address <the cluster>` in a subprocess (SPEC: the module's)."""
    cmd = [sys.executable, "-m", "afcjax.cli", "sweep", spec or cluster["spec"], "--out", out, "--chunk-size",
           str(chunk), "--engine", "ray", "--address", cluster["address"], *extra]
    proc = subprocess.Popen(cmd, env=cluster["env"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    cluster["drivers"].append(proc)
    return proc


def _wait_for(condition, proc, what: str, timeout: float = TIMEOUT):
    """Poll ``condition()`` until it returns something true; fail if ``proc`` ends first or time runs out."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = condition()
        if found:
            return found
        assert proc.poll() is None, f"the sweep ended before {what}: {proc.communicate()}"
        time.sleep(0.02)
    pytest.fail(f"timed out waiting for {what}")


def _completed(out) -> list[int]:
    """The chunks the manifest lists (none before it exists)."""
    manifest = sweep_store.read_manifest(out) if os.path.isdir(out) else None
    return manifest["completed"] if manifest else []


def _assert_rows(cluster, out):
    rows = sweep_store.read_results(out).to_pandas()
    assert rows["walk_index"].tolist() == list(range(N_WALKS))  # every walk once, none duplicated
    pd.testing.assert_frame_equal(rows, cluster["ref"])  # exact


def _workers(out) -> set[int]:
    """Pids of the worker processes that computed the chunks (each chunk's metadata)."""
    return {json.loads(pq.read_schema(sweep_store.chunk_path(out, c)).metadata[sweep_store.METADATA_KEY])["worker"]["pid"]
            for c in range(N_CHUNKS)}


def test_sweep_through_the_cluster_equals_one_process(cluster):
    out = str(cluster["root"] / "plain")
    proc = _ray_sweep(cluster, out)
    stdout, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 0, err
    assert f"{N_WALKS} walks in {N_CHUNKS} chunks of {CHUNK}" in stdout and "on Ray:" in stdout
    _assert_rows(cluster, out)
    assert len(_workers(out)) == 2  # both worker nodes ran chunks
    session = sweep_store.read_manifest(out)["sessions"][-1]
    assert session["engine"]["name"] == "ray" and session["engine"]["cpus_per_task"] == 1
    assert sum(w["chunks"] for w in session["engine"]["workers"].values()) == N_CHUNKS
    assert {w["device"]["count"] for w in session["engine"]["workers"].values()} == {1}
    assert all(0 < w["busy_s"] < session["wall_s"] for w in session["engine"]["workers"].values())
    # RAY_worker_niceness=0 adds nothing to the niceness that `ray start` inherited from this process (which CI
    # may run under `nice`)
    assert {w["niceness"] for w in session["engine"]["workers"].values()} == {os.nice(0)}


def test_a_local_instance_runs_workers_at_niceness_0_unless_told(monkeypatch):
    """Ray's workers default to niceness 15 and lose the CPU to any other process (benchmarks/RESULTS.md,
    session 20: 22 % slower beside one busy process on 2 cores); the instance a sweep starts sets 0, a cluster
    joined by --address keeps its own setting, and RAY_worker_niceness in the environment decides."""
    from afcjax.sweep import ray_engine

    monkeypatch.delenv("RAY_worker_niceness", raising=False)
    assert ray_engine.RayEngine()._local_config() == {"_system_config": {"worker_niceness": 0}}
    assert ray_engine.RayEngine("127.0.0.1:6379")._local_config() == {}
    monkeypatch.setenv("RAY_worker_niceness", "15")
    assert ray_engine.RayEngine()._local_config() == {}


def _start_times(pids) -> dict[int, int]:
    """pid -> start time (clock ticks since boot) of those of ``pids`` that run (zombies aside)."""
    found = {}
    for pid in pids:
        try:
            fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] != "Z":
            found[pid] = int(fields[19])
    return found


def test_a_killed_driver_takes_its_own_ray_instance_with_it(tmp_path):
    """Issue 37: after `kill -9` of a sweep that had started a Ray instance of its own (no --address), two Ray
    agents outlived it. The driver is killed as soon as its instance runs (agents up); every process of the
    instance is gone shortly after (afcjax.sweep.reaper)."""
    token = tmp_path / "token"
    token.write_text(secrets.token_hex(32))  # not ~/.ray's
    env = dict(os.environ, RAY_AUTH_TOKEN_PATH=str(token))
    env.pop("XLA_FLAGS", None)
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    with open(tmp_path / "driver.log", "w") as log:
        proc = subprocess.Popen([sys.executable, "-m", "afcjax.cli", "sweep", str(spec), "--out", str(tmp_path / "out"),
                                 "--chunk-size", str(CHUNK), "--engine", "ray"], env=env, stdout=log,
                                stderr=subprocess.STDOUT, start_new_session=True)
    instance = {}
    try:
        def started():
            found = _cluster_processes([], known=[proc.pid]) - {proc.pid}
            titles = {pid: _title(pid) for pid in found}
            up = any("afcjax/sweep/reaper.py" in t for t in titles.values()) and any(
                t.startswith("ray::") and "Agent" in t for t in titles.values())
            return {pid for pid, t in titles.items() if "reaper.py" not in t} if up else None

        ray_processes = _wait_for(started, proc, "the driver's Ray instance", timeout=TIMEOUT)
        time.sleep(1.0)  # the reaper looks for new processes every 0.5 s
        instance = _start_times(_cluster_processes([], known=[proc.pid]) - {proc.pid} | ray_processes)
        proc.kill()
        proc.wait()
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and _start_times(instance).items() & instance.items():
            time.sleep(0.2)
        left = {pid: _title(pid) for pid, start in _start_times(instance).items() if instance[pid] == start}
        assert not left, (left, (tmp_path / "driver.log").read_text())
    finally:
        proc.kill()
        proc.wait()
        for pid, start in _start_times(instance).items():  # a failure above: what the test started, by id
            if instance[pid] == start:
                os.kill(pid, signal.SIGKILL)


def _title(pid: int) -> str:
    try:
        return open(f"/proc/{pid}/cmdline").read()
    except OSError:
        return ""


def test_a_worker_killed_mid_chunk_is_retried(cluster):
    """A worker process frozen (SIGSTOP) while its title says it runs a chunk, then SIGKILLed: that chunk's result
    never came back, so the sweep completes only through Ray's retry of the task."""
    out = str(cluster["root"] / "worker-killed")
    proc = _ray_sweep(cluster, out)
    _wait_for(lambda: _completed(out), proc, "the first chunk")

    def freeze_a_running_task():
        for pid in _cluster_processes(cluster["groups"]):
            if _title(pid).startswith(TASK_TITLE):
                os.kill(pid, signal.SIGSTOP)
                if _title(pid).startswith(TASK_TITLE):  # frozen mid-chunk: it cannot finish it now
                    return pid
                os.kill(pid, signal.SIGCONT)
        return None

    victim = _wait_for(freeze_a_running_task, proc, "a worker running a chunk")
    os.kill(victim, signal.SIGKILL)
    _, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 0, err
    _assert_rows(cluster, out)


def test_a_killed_driver_is_resumed(cluster):
    out = str(cluster["root"] / "driver-killed")
    proc = _ray_sweep(cluster, out)
    _wait_for(lambda: _completed(out), proc, "the first chunk")
    proc.kill()
    proc.communicate()
    done = sweep_store.read_manifest(out)
    assert 1 <= len(done["completed"]) < N_CHUNKS and not done["complete"], done["completed"]
    resumed = _ray_sweep(cluster, out, "--resume")
    _, err = resumed.communicate(timeout=TIMEOUT)
    assert resumed.returncode == 0, err
    manifest = sweep_store.read_manifest(out)
    assert manifest["sessions"][-1]["chunks_todo"] == N_CHUNKS - len(done["completed"])  # those, no more
    _assert_rows(cluster, out)


def test_a_failing_task_names_its_chunk_and_keeps_the_others(cluster, monkeypatch):
    """A task that raises is not retried: the sweep stops with an error naming the chunk, the chunks that
    finished stay recorded, and --resume finishes the sweep with the reference rows."""
    from afcjax.sweep import plan as sweep_plan
    from afcjax.sweep import ray_engine
    from afcjax.sweep import run as sweep_run
    from afcjax.sweep import spec as sweep_spec

    monkeypatch.setenv("RAY_AUTH_TOKEN_PATH", cluster["env"]["RAY_AUTH_TOKEN_PATH"])
    make_plan = sweep_plan.make_plan
    broken = N_CHUNKS - 1  # the last chunk: its task gets a batch that is not one

    def plan_with_a_broken_chunk(*args):
        plan = make_plan(*args)
        plan.batches[broken] = "not a batch"
        return plan

    monkeypatch.setattr(sweep_run, "make_plan", plan_with_a_broken_chunk)
    spec, out = sweep_spec.load(cluster["spec"]), str(cluster["root"] / "task-failed")
    with pytest.raises(ray_engine.TaskFailed, match=rf"chunk {broken} \(walks 192-199\) failed on Ray \(RayTaskError"):
        sweep_run.run_sweep(spec, out, chunk_size=CHUNK, engine=ray_engine.RayEngine(cluster["address"]))
    manifest = sweep_store.read_manifest(out)
    assert manifest["completed"] and broken not in manifest["completed"] and not manifest["complete"]
    monkeypatch.setattr(sweep_run, "make_plan", make_plan)
    resumed = _ray_sweep(cluster, out, "--resume")
    _, err = resumed.communicate(timeout=TIMEOUT)
    assert resumed.returncode == 0, err
    _assert_rows(cluster, out)


def test_a_float64_sweep_is_float64_on_the_workers(cluster):
    """The sweep's precision reaches the workers: a float64 spec gives the rows of the float64 reference."""
    spec = cluster["root"] / "float64.toml"
    spec.write_text(TINY.replace("max_time = 4.0", 'max_time = 4.0\nprecision = "float64"'))
    ref = str(cluster["root"] / "float64-ref")
    reference = subprocess.run([sys.executable, "-m", "afcjax.cli", "--cpu-devices", "1", "sweep", str(spec), "--out",
                                ref, "--chunk-size", "8"], env=cluster["env"], capture_output=True, text=True,
                               timeout=TIMEOUT)
    assert reference.returncode == 0, reference.stderr
    out = str(cluster["root"] / "float64")
    proc = _ray_sweep(cluster, out, spec=str(spec), chunk=8)
    _, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 0, err
    rows = sweep_store.read_results(out).to_pandas()
    u_f = rows["u_f_final"].dropna().to_numpy()
    assert (u_f.astype(np.float32).astype(np.float64) != u_f).any()  # a float32 walk's u_f all round-trip
    pd.testing.assert_frame_equal(rows, sweep_store.read_results(ref).to_pandas())


def test_a_worker_with_other_versions_or_other_code_is_refused(tmp_path):
    """Issue 37: the check compared afcjax's version number, which never changes between commits, so a node
    running other code passed; the versions now hold a digest of the installed package's files."""
    import afcjax
    from afcjax.sweep import ray_engine
    from afcjax.sweep import run as sweep_run
    from afcjax.sweep.plan import Chunk

    driver = {"afcjax": "0.1.0", "afcjax_files": "5a8e0c3d91b2f4a7", "jax": "0.10.2"}
    worker = {"host": "node-7", "pid": 99, "node": "n", "device": {}, "run_s": 1.0,
              "versions": {"afcjax": "0.1.0", "afcjax_files": "5a8e0c3d91b2f4a7", "jax": "0.9.0"}}
    with pytest.raises(ray_engine.TaskFailed, match=r"chunk 3 ran on worker node-7 pid 99 whose versions differ "
                                                    r"from this process's \(here, there\): jax 0.10.2 vs 0.9.0"):
        ray_engine.RayEngine()._check(Chunk(3, 0, (24, 25)), worker, driver)
    worker["versions"].update(jax="0.10.2", afcjax_files="77c01f9e2d4b5a60")  # same version number, other code
    with pytest.raises(ray_engine.TaskFailed, match="afcjax_files 5a8e0c3d91b2f4a7 vs 77c01f9e2d4b5a60"):
        ray_engine.RayEngine()._check(Chunk(3, 0, (24, 25)), worker, driver)
    package = os.path.dirname(afcjax.__file__)
    assert sweep_run.versions()["afcjax_files"] == sweep_run.files_digest(package)
    copy = shutil.copytree(package, tmp_path / "afcjax", ignore=shutil.ignore_patterns("__pycache__"))
    assert sweep_run.files_digest(str(copy)) == sweep_run.files_digest(package)
    with open(copy / "sweep" / "run.py", "a") as f:
        f.write("# one more line\n")
    assert sweep_run.files_digest(str(copy)) != sweep_run.files_digest(package)


@pytest.mark.parametrize("argv, message", [
    (["--engine", "spark"], "argument --engine: invalid choice: 'spark'"),
    (["--address", "127.0.0.1:6379"], "--address goes with --engine ray"),
    (["--cpus-per-task", "2"], "--cpus-per-task goes with --engine ray"),
    (["--engine", "ray", "--cpus-per-task", "0"], "--cpus-per-task must be an integer >= 1; got 0"),
    (["--engine", "ray", "--gpus-per-task", "-1"], "--gpus-per-task must be an integer >= 0; got -1"),
    (["--engine", "ray", "--address", " "], "--address must name a Ray cluster"),
])
def test_engine_options_are_checked_before_any_work(tmp_path, capsys, argv, message):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    try:
        code = cli.main(["sweep", str(spec), "--out", str(out), *argv])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    assert code == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_engine_ray_without_ray_installed_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.delitem(sys.modules, "afcjax.sweep.ray_engine", raising=False)
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError, as where it is not installed
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    assert cli.main(["sweep", str(spec), "--out", str(tmp_path / "out"), "--engine", "ray"]) == 2
    err = capsys.readouterr().err
    assert "--engine ray needs Ray" in err and "pip install 'afcjax[ray]'" in err
    assert not (tmp_path / "out").exists()
