"""Studies on a real Dask cluster (issue 24): a ``dask scheduler`` and ``dask worker`` processes
started as separate processes in their own folders (not the checkout), bound to 127.0.0.1, and
the faults a cluster has: a worker killed, the scheduler lost, the client interrupted. The
reference is always the same study run serially: bit for bit, nothing lost or doubled."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from bench import scenario
from bench.errors import BenchError
from bench.study import harness, workers
from bench.study.results import result_document
from bench.study.store import STORE_NAME, Store
from tests.conftest import ROOT

distributed = pytest.importorskip("distributed")

DASK = Path(sys.executable).with_name("dask")
THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
# worker processes as a cluster starts them: no thread settings (conftest sets them for tests)
WORKER_ENV = {k: v for k, v in os.environ.items() if k not in THREAD_VARS}
START_TIMEOUT_S = 180.0  # two cores shared by several test sessions: imports take a while


class Cluster:
    """A scheduler and workers, each its own process in its own folder under ``root``."""

    def __init__(self, root: Path):
        self.root, self.procs, self.address, self._starts = root, {}, None, 0

    def _spawn(self, name: str, args: list[str]) -> subprocess.Popen:
        folder = self.root / name
        folder.mkdir(parents=True, exist_ok=True)
        log = (folder / "log.txt").open("w")
        proc = subprocess.Popen([str(DASK), *args], cwd=folder, env=WORKER_ENV, stdout=log,
                                stderr=subprocess.STDOUT)
        self.procs[name] = proc
        return proc

    def start_scheduler(self) -> str:
        self._starts += 1
        self.scheduler_file = self.root / f"scheduler-{self._starts}.json"
        self._spawn(f"scheduler-{self._starts}", [
            "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
            "--scheduler-file", str(self.scheduler_file)])
        deadline = time.monotonic() + START_TIMEOUT_S
        while not self.scheduler_file.exists():  # written once the scheduler listens
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        self.address = json.loads(self.scheduler_file.read_text())["address"]
        assert self.address.startswith("tcp://127.0.0.1:")
        return self.address

    def start_workers(self, n: int, prefix: str = "worker") -> None:
        for k in range(1, n + 1):
            self._spawn(f"{prefix}-{k}", [
                "worker", "--scheduler-file", str(self.scheduler_file), "--nthreads", "1",
                "--no-nanny", "--host", "127.0.0.1", "--no-dashboard"])
        live = sum(1 for name, proc in self.procs.items()
                   if not name.startswith("scheduler") and proc.poll() is None)
        with distributed.Client(self.address, timeout="60s") as client:
            client.wait_for_workers(live, timeout=START_TIMEOUT_S)

    def kill(self, name: str, sig=signal.SIGKILL) -> None:
        proc = self.procs[name]
        proc.send_signal(sig)
        proc.wait(timeout=60)

    def close(self) -> None:
        """Workers first (a worker whose scheduler is gone keeps trying to reach it), then the
        scheduler; what does not end on SIGTERM within 10 s is killed."""
        ordered = sorted(self.procs.items(), key=lambda item: item[0].startswith("scheduler"))
        for _, proc in ordered:
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()


@pytest.fixture
def cluster(tmp_path):
    c = Cluster(tmp_path / "cluster")
    c.start_scheduler()
    c.start_workers(2)
    yield c
    c.close()


def _strip_time(runs):
    return [{k: v for k, v in r.items() if k != "seconds"}
            | {"extra": {k: v for k, v in r["extra"].items() if k != "simulate_seconds"}}
            for r in runs]


def _statistics(store) -> list:
    doc = result_document(store)
    return [(c["params"], c["runs"], c["converged"], c["stats"]) for c in doc["cases"]]


def _study_copy(folder: Path, text: str, name: str) -> Path:
    """A scenario in ``folder`` whose plant model is named relative to it (as a user's is)."""
    folder.mkdir(parents=True, exist_ok=True)
    model = os.path.relpath(ROOT / "models" / "f14.toml", folder)
    path = folder / name
    path.write_text(text.replace("MODEL", model))
    return path


SMALL = """schema_version = 1
name = "cluster-small"
description = "F-14 in light and severe turbulence: each run flies its own gusts in the worker"
seed = 7
seeds = 60
[plant]
model = "MODEL"
[plant.flight_condition]
altitude_m = 152.4
[input]
kind = "3211"
amplitude = 1.0
pulse_s = 1.5
start_s = 1.0
[record]
rate_hz = 32.0
duration_s = 30.0
[noise]
level = 0.05
[identify]
band_rad_s = [0.1, 10.0]
points = 200
[matrix]
"turbulence.severity" = ["light", "severe"]
"identify.method" = ["czt-eem-oem", "fft-ls"]
"""
SMALL_SEEDS = 60
SMALL_RUNS = 4 * SMALL_SEEDS


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The small study's file (beside no checkout) and its serial runs and statistics."""
    path = _study_copy(tmp_path_factory.mktemp("study"), SMALL, "small.toml")
    sc = scenario.load(path)
    store = harness.open_store(sc, tmp_path_factory.mktemp("serial"), resume=False, fresh=True)
    with store:
        harness.run_study(sc, SMALL_SEEDS, store, workers=1)
        return path, _strip_time(store.runs()), _statistics(store)


def _count(out: Path) -> int:
    path = out / STORE_NAME
    if not path.exists():
        return 0
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=30) as con:
        try:
            return con.execute("SELECT count(*) FROM runs").fetchone()[0]
        except sqlite3.OperationalError:  # the table not created yet
            return 0


def _wait_for_runs(out: Path, n: int, alive, timeout_s: float = 600.0) -> int:
    """Poll the store until it holds ``n`` runs (while ``alive()``); the count seen."""
    deadline = time.monotonic() + timeout_s
    while (seen := _count(out)) < n:
        assert alive(), f"the study ended with {seen} of {n} runs stored"
        assert time.monotonic() < deadline, f"{seen} of {n} runs stored after {timeout_s} s"
        time.sleep(0.02)
    return seen


class _InThread:
    """``run_study`` of ``path`` on ``address`` into ``out``, in a thread of this process."""

    def __init__(self, path, out, address, resume=False):
        self.error, self.wall = None, None

        def go():
            sc = scenario.load(path)
            try:
                store = harness.open_store(sc, out, resume=resume, fresh=not resume)
                with store:
                    self.wall = harness.run_study(sc, SMALL_SEEDS, store, dask_address=address)
            except BaseException as exc:  # handed to the test
                self.error = exc

        self.thread = threading.Thread(target=go, daemon=True)
        self.thread.start()

    def join(self, timeout=900):
        self.thread.join(timeout)
        assert not self.thread.is_alive(), "the study did not end"


def _assert_as_serial(out: Path, small) -> None:
    _, serial_runs, serial_stats = small
    with Store.open_existing(out) as store:
        runs = store.runs()
        assert len(runs) == SMALL_RUNS  # nothing lost, nothing doubled (primary key)
        assert _strip_time(runs) == serial_runs
        assert _statistics(store) == serial_stats


@pytest.mark.slow
def test_the_shipped_turbulence_study_on_a_cluster_equals_serial(cluster, tmp_path,
                                                               monkeypatch):
    # the client in a folder of its own too, the scenario named relative to it: before issue
    # 24 the workers read '../../models/f16.toml' against their own folder and a third of the
    # cases failed in every run
    seeds = 2
    client_dir = tmp_path / "client"
    client_dir.mkdir()
    monkeypatch.chdir(client_dir)
    path = os.path.relpath(ROOT / "scenarios" / "studies" / "turbulence.toml", client_dir)
    sc = scenario.load(path)
    assert sc.base_dir.is_absolute()
    with harness.open_store(sc, client_dir / "dask", resume=False, fresh=True) as store:
        harness.run_study(sc, seeds, store, dask_address=cluster.address)
        on_dask, dask_stats = store.runs(), _statistics(store)
        assert store.meta()["blas_threads"] == 1
    with harness.open_store(sc, client_dir / "serial", resume=False, fresh=True) as store:
        harness.run_study(sc, seeds, store, workers=1)
        serial, serial_stats = store.runs(), _statistics(store)
    assert len(on_dask) == len(sc.cases) * seeds == 128
    assert not [r for r in on_dask if r["reason"].startswith("failed")]
    assert _strip_time(on_dask) == _strip_time(serial)
    assert dask_stats == serial_stats


@pytest.mark.slow
def test_a_worker_killed_mid_study_loses_and_doubles_nothing(cluster, small, tmp_path):
    out = tmp_path / "dask"
    study = _InThread(small[0], out, cluster.address)
    seen = _wait_for_runs(out, SMALL_RUNS // 3, study.thread.is_alive)
    cluster.kill("worker-1")  # SIGKILL: its tasks in flight are lost with it
    print(f"worker-1 killed with {seen} of {SMALL_RUNS} runs stored", file=sys.stderr)
    study.join()
    assert study.error is None, study.error
    assert seen < SMALL_RUNS
    _assert_as_serial(out, small)


@pytest.mark.slow
def test_a_lost_scheduler_ends_the_study_cleanly_and_resume_completes_it(cluster, small,
                                                                         tmp_path):
    out = tmp_path / "dask"
    study = _InThread(small[0], out, cluster.address)
    _wait_for_runs(out, SMALL_RUNS // 3, study.thread.is_alive)
    cluster.kill("scheduler-1")
    study.join()
    assert isinstance(study.error, BenchError), study.error
    message = str(study.error)
    assert "lost the scheduler" in message and "--resume" in message
    assert "\n" not in message
    stored = _count(out)
    print(f"scheduler lost with {stored} of {SMALL_RUNS} runs stored", file=sys.stderr)
    assert SMALL_RUNS // 3 <= stored < SMALL_RUNS
    for name in ("worker-1", "worker-2"):
        cluster.kill(name, signal.SIGTERM)
    cluster.start_scheduler()
    cluster.start_workers(2, prefix="extra")
    again = _InThread(small[0], out, cluster.address, resume=True)
    again.join()
    assert again.error is None, again.error
    _assert_as_serial(out, small)


@pytest.mark.slow
def test_an_interrupted_client_leaves_a_consistent_resumable_store(cluster, small, tmp_path):
    out = tmp_path / "dask"
    proc = subprocess.Popen([sys.executable, "-m", "bench", "run", str(small[0]), "--dask",
                             cluster.address, "--out", str(out)], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_runs(out, SMALL_RUNS // 3, lambda: proc.poll() is None)
    proc.send_signal(signal.SIGINT)  # Ctrl-C
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err[-2000:]
    assert "interrupted" in err and "Traceback" not in err
    with sqlite3.connect(out / STORE_NAME) as con:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    stored = _count(out)
    print(f"client interrupted with {stored} of {SMALL_RUNS} runs stored", file=sys.stderr)
    assert SMALL_RUNS // 3 <= stored < SMALL_RUNS
    again = _InThread(small[0], out, cluster.address, resume=True)
    again.join()
    assert again.error is None, again.error
    _assert_as_serial(out, small)


@pytest.mark.slow
def test_tasks_run_single_threaded_on_a_worker_started_without_thread_settings(cluster, small,
                                                                               tmp_path):
    with distributed.Client(cluster.address, timeout="60s") as client:
        outside = client.run(workers.blas_threads)  # the worker's own pools, untouched
    if (os.cpu_count() or 1) > 1:  # the check can fail: without the limit there would be more
        assert all(n > 1 for n in outside.values()), outside
    out = tmp_path / "dask"
    study = _InThread(small[0], out, cluster.address)
    study.join()
    assert study.error is None, study.error
    with Store.open_existing(out) as store:
        assert store.meta()["blas_threads"] == 1  # the largest count inside any task


@pytest.mark.slow
def test_a_file_a_worker_cannot_read_is_refused_in_one_line_naming_worker_and_file(cluster,
                                                                                  tmp_path):
    missing = tmp_path / "on-the-client-only.toml"
    with distributed.Client(cluster.address, timeout="60s") as client:
        harness._check_workers(client, cluster.address, [ROOT / "models" / "f14.toml"])
        with pytest.raises(BenchError) as err:
            harness._check_workers(client, cluster.address, [missing])
    text = str(err.value)
    assert "\n" not in text and str(missing) in text and "worker tcp://127.0.0.1:" in text


def test_versions_that_decide_the_numbers_are_compared():
    here = workers.numeric_versions()
    assert set(workers.NUMERIC_PACKAGES) <= set(here) and here["numpy"]
    assert workers.version_mismatch(here, dict(here)) is None
    assert workers.version_mismatch(here, {**here, "scipy": "0.1"}) == \
        f"scipy {here['scipy']} here, 0.1 there"
    other_code = {**here, "loes-bench source": "0" * 16}
    assert workers.version_mismatch(here, other_code).startswith("loes-bench source")


def test_unreadable_names_the_first_file_and_why(tmp_path):
    there = tmp_path / "there.toml"
    there.write_text("x = 1\n")
    assert workers.unreadable([there, tmp_path]) is None
    problem = workers.unreadable([there, tmp_path / "gone.toml"])
    assert problem.startswith(str(tmp_path / "gone.toml")) and "No such file" in problem


def test_a_scenario_resolves_its_folder_once_at_load(tmp_path, monkeypatch):
    path = _study_copy(tmp_path / "study", SMALL, "small.toml")
    monkeypatch.chdir(tmp_path)
    sc = scenario.load(Path("study") / "small.toml")
    monkeypatch.chdir(ROOT)  # a worker's folder: the paths hold from anywhere
    assert sc.base_dir == path.parent.resolve()
    assert sc.files() == [(ROOT / "models" / "f14.toml").resolve()]
    assert workers.unreadable(sc.files()) is None


def test_one_blas_thread_inside_the_block():
    import numpy as np  # noqa: F401  (loads the BLAS pool)

    with workers.one_blas_thread():
        assert workers.blas_threads() == 1


@pytest.mark.slow
def test_the_scale_tool_measures_a_small_study():
    from bench.tools import scale

    r = scale.measure(runs=50, workers=2, store_rows=200)
    assert r["runs"] == 50 and r["store_writes"] == 2  # chunks of 25
    assert r["identifications_per_s"] == pytest.approx(50 / r["wall_s"])
    assert 0 < r["store_write_s"] < r["wall_s"] and r["workers_cpu_s"] > 0
    assert r["store_ceiling_rows"] == 200 and r["store_ceiling_rows_per_s"] > 0
