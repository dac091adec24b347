"""Harness: cases x seeds against truth, the store, determinism, resume."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from bench import scenario
from bench.plants import tf
from bench.study import harness
from bench.study.results import result_document
from bench.study.store import Store
from tests.conftest import ROOT


def _run(sc, out, seeds, workers=1, resume=False):
    store = harness.open_store(sc, out, resume=resume, fresh=False)
    with store:
        harness.run_study(sc, seeds, store, workers=workers)
        return result_document(store), store.runs()


def _strip_time(runs):
    return [{k: v for k, v in r.items() if k != "seconds"}
            | {"extra": {k: v for k, v in r["extra"].items() if k != "simulate_seconds"}}
            for r in runs]


def _turbulent_f14(severities=("none", "moderate"), seed=2016):
    """``f14_3211`` at 10 % noise flown at 500 ft through the given severities."""
    text = (ROOT / "scenarios" / "f14_3211.toml").read_text().replace(
        '"noise.level" = [0.0, 0.1, 0.2, 0.3]',
        f'"noise.level" = [0.1]\n"turbulence.severity" = {json.dumps(list(severities))}')
    text = text.replace("seed = 2016", f"seed = {seed}")
    text += "\n[plant.flight_condition]\naltitude_m = 152.4\n"
    return scenario.loads(text, ROOT / "scenarios" / "f14_turbulence.toml")


@pytest.fixture(scope="module")
def table2_small(tmp_path_factory):
    sc = scenario.load(ROOT / "scenarios" / "table2.toml")
    return _run(sc, tmp_path_factory.mktemp("t2"), seeds=12)


def test_reduced_table2(table2_small):
    doc, _ = table2_small
    assert len(doc["cases"]) == 28
    by = {(c["params"]["excitation"], c["params"]["noise.level"], c["params"]["identify.method"]):
          c for c in doc["cases"]}
    for exc in ("3211", "sweep"):
        quiet = by[(exc, 0.0, "czt-eem-oem")]
        # noise-free: the OEM lands on the complex least-squares LOES of the input's spectrum
        assert quiet["stats"]["zeta"]["mean"] == pytest.approx(
            quiet["truth_complex_ls"]["zeta"], rel=5e-3)
        assert quiet["stats"]["zeta"]["std"] < 1e-12  # every seed is the same clean record
        loud_p, loud_t = by[(exc, 0.3, "czt-eem-oem")], by[(exc, 0.3, "fft-ls")]
        assert loud_p["converged"] == loud_p["runs"] == 12
        assert loud_t["stats"]["tau_s"]["std"] > loud_p["stats"]["tau_s"]["std"]
        assert loud_p["truth"]["cost"] < 10


def test_result_document_contract(table2_small):
    doc, _ = table2_small
    case = doc["cases"][0]
    assert doc["schema_version"] == 1 and doc["scenario"] == "table2"
    assert {"zeta", "omega_rad_s", "tau_s", "inv_t_theta2_rad_s", "cost"} <= set(case["truth"])
    for key in ("zeta", "omega_rad_s", "tau_s", "inv_t_theta2_rad_s"):
        assert {"mean", "std", "bias", "rmse", "std_error_mean"} <= set(case["stats"][key])
    assert case["runs"] == 12 and case["seconds_per_run"] > 0


def test_same_scenario_same_numbers_serial_and_parallel(tmp_path):
    sc = scenario.load(ROOT / "scenarios" / "f14_3211.toml")
    _, serial = _run(sc, tmp_path / "a", seeds=6)
    _, again = _run(sc, tmp_path / "b", seeds=6)
    _, parallel = _run(sc, tmp_path / "c", seeds=6, workers=2)
    assert _strip_time(serial) == _strip_time(again) == _strip_time(parallel)


def test_turbulence_same_seed_same_numbers_serial_and_parallel(tmp_path, monkeypatch):
    sc = _turbulent_f14()
    _, serial = _run(sc, tmp_path / "a", seeds=4)
    _, again = _run(sc, tmp_path / "b", seeds=4)
    simulated_here = []  # per-run simulation happens in the workers, never in this process
    original = tf.TfPlant.simulate

    def spy(self, *args, **kwargs):
        simulated_here.append(os.getpid())
        return original(self, *args, **kwargs)

    from bench.study.prepare import prepare_all
    preps = prepare_all(sc)
    monkeypatch.setattr(tf.TfPlant, "simulate", spy)
    store = harness.open_store(sc, tmp_path / "c", resume=False, fresh=False)
    with store:
        harness.run_study(sc, 4, store, workers=2, preps=preps, chunk_size=3)
        parallel = store.runs()
    assert not simulated_here
    assert _strip_time(serial) == _strip_time(again) == _strip_time(parallel)
    turbulent = [r for r in serial if sc.cases[r["case_index"]].turbulence["severity"] != "none"]
    assert len({r["estimate"]["tau_s"] for r in turbulent}) == len(turbulent)  # each its gusts
    assert all("simulate_seconds" in r["extra"] for r in turbulent)
    _, other = _run(_turbulent_f14(seed=2017), tmp_path / "d", seeds=4)
    assert all(a["estimate"] != b["estimate"] for a, b in zip(serial, other, strict=True))


def test_a_worker_builds_the_plant_once_from_the_case(monkeypatch):
    from bench.study import prepare

    sc = _turbulent_f14(("moderate",))
    prep = prepare.prepare_all(sc)[0]
    lean = harness._lean({0: prep})[0]
    assert lean.plant is None and lean.base_dir == sc.base_dir
    monkeypatch.setattr(prepare, "_CACHE", prepare._Cache())  # a fresh worker process
    built = prepare.plant_for(lean)
    assert built is not prep.plant and built is prepare.plant_for(lean)
    assert built.describe() == prep.plant.describe()
    assert harness.run_one(lean, sc.seed, 3).to_row() | {"seconds": 0, "extra": {}} == \
        harness.run_one(prep, sc.seed, 3).to_row() | {"seconds": 0, "extra": {}}


def test_resume_completes_without_repeating(tmp_path):
    sc = scenario.load(ROOT / "scenarios" / "f14_sweep.toml")
    _, full = _run(sc, tmp_path / "full", seeds=6)
    _run(sc, tmp_path / "part", seeds=3)
    with pytest.raises(Exception, match="pass --resume"):
        harness.open_store(sc, tmp_path / "part", resume=False, fresh=False)
    _, resumed = _run(sc, tmp_path / "part", seeds=6, resume=True)
    assert _strip_time(resumed) == _strip_time(full)


def test_store_of_another_study_is_not_reused(tmp_path):
    a = scenario.load(ROOT / "scenarios" / "f14_3211.toml")
    b = scenario.load(ROOT / "scenarios" / "f14_sweep.toml")
    _run(a, tmp_path, seeds=1)
    with pytest.raises(Exception, match="another study"):
        harness.open_store(b, tmp_path, resume=True, fresh=False)


def test_failed_fit_is_recorded_not_raised(tmp_path):
    text = (ROOT / "scenarios" / "f14_3211.toml").read_text()
    text = text.replace('method = "czt-eem-oem"', 'method = "fft-ls"').replace(
        "duration_s = 30.0", "duration_s = 12.0").replace(
        '"identify.method" = ["czt-eem-oem", "fft-ls"]', "").replace(
        "band_rad_s = [0.1, 10.0]\npoints = 200", "band_rad_s = [0.1, 1.5]\npoints = 200")
    sc = scenario.loads(text, ROOT / "scenarios" / "short.toml")
    doc, runs = _run(sc, tmp_path, seeds=2)
    assert all(not r["converged"] and "FFT points in the band" in r["reason"] for r in runs)
    assert doc["cases"][0]["converged"] == 0 and doc["cases"][0]["stats"]["zeta"]["n"] == 0


@pytest.mark.slow
def test_killed_study_resumes_to_the_same_results(tmp_path):
    sc_path = ROOT / "scenarios" / "table2.toml"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "bench", "run", str(sc_path), "--seeds", "40", "--out"]
    proc = subprocess.Popen([*cmd, str(tmp_path / "killed")], env=env, cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    db = tmp_path / "killed" / "results.sqlite"
    deadline = time.time() + 60
    stored = 0
    while time.time() < deadline and stored < 100:
        time.sleep(0.2)
        if db.exists():
            try:
                with sqlite3.connect(db) as con:
                    stored = con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
            except sqlite3.OperationalError:
                pass
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert 0 < stored < 28 * 40, "the study was not killed midway"
    subprocess.run([*cmd, str(tmp_path / "killed"), "--resume"], env=env, cwd=tmp_path,
                   check=True, capture_output=True)
    subprocess.run([*cmd, str(tmp_path / "whole")], env=env, cwd=tmp_path, check=True,
                   capture_output=True)
    with Store.open_existing(tmp_path / "killed") as a:
        ra = a.runs()
    with Store.open_existing(tmp_path / "whole") as b:
        rb = b.runs()
    assert len(ra) == 28 * 40
    assert _strip_time(ra) == _strip_time(rb)


@pytest.mark.slow
def test_dask_local_cluster_equals_serial(tmp_path):
    # calm and turbulent cases: the workers build the plant and fly each run's own gusts
    distributed = pytest.importorskip("distributed")
    sc = _turbulent_f14(("none", "light", "severe"))
    _, serial = _run(sc, tmp_path / "serial", seeds=4)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        store = harness.open_store(sc, tmp_path / "dask", resume=False, fresh=False)
        with store:
            harness.run_study(sc, 4, store, dask_address=cluster.scheduler_address,
                              chunk_size=3)
            on_dask = store.runs()
    assert _strip_time(on_dask) == _strip_time(serial)


def test_crlb_and_efficiency_in_the_statistics(table2_small):
    doc, _ = table2_small
    by = {(c["params"]["excitation"], c["params"]["noise.level"], c["params"]["identify.method"]):
          c for c in doc["cases"]}
    st = by[("3211", 0.3, "czt-eem-oem")]["stats"]
    for key in ("zeta", "omega_rad_s", "tau_s"):
        assert st[key]["crlb_std"] > 0 and 0.3 < st[key]["efficiency"] < 1.6
        # the band's DFT bins carry less information than the whole record (a subset of the
        # bins: a wrong bin weight would break it), and the fit is close to efficient in its
        # band (12 seeds: ~20 % Monte Carlo error in a std)
        assert st[key]["crlb_band_std"] > st[key]["crlb_std"]
        assert 0.7 < st[key]["band_efficiency"] < 1.4
    assert by[("3211", 0.0, "czt-eem-oem")]["stats"]["zeta"]["crlb_std"] is None


@pytest.mark.slow
def test_killed_study_leaves_no_workers(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "bench", "run",
                             str(ROOT / "scenarios" / "table2.toml"), "--seeds", "200",
                             "--workers", "2", "--out", str(tmp_path / "s")], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    db = tmp_path / "s" / "results.sqlite"
    deadline = time.time() + 60
    while time.time() < deadline and not db.exists():
        time.sleep(0.2)
    time.sleep(3.0)  # the pool is up and working
    children = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True,
                              text=True).stdout.split()
    assert children, "no worker processes were started"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.time() + 20
    alive = children
    while alive and time.time() < deadline:
        time.sleep(0.2)
        alive = [c for c in children if os.path.exists(f"/proc/{c}")
                 and "zombie" not in open(f"/proc/{c}/status").read().lower()]
    assert not alive, f"workers {alive} outlived the killed study"


def test_resume_refuses_when_a_read_file_changed(tmp_path):
    model = tmp_path / "plant.toml"
    model.write_text((ROOT / "models" / "f14.toml").read_text())
    text = (ROOT / "scenarios" / "f14_3211.toml").read_text().replace(
        'model = "../models/f14.toml"', 'model = "plant.toml"')
    sc = scenario.loads(text, tmp_path / "s.toml")
    _run(sc, tmp_path / "out", seeds=2)
    model.write_text(model.read_text() + "\n# edited\n")  # same plant, other bytes
    sc2 = scenario.loads(text, tmp_path / "s.toml")
    with pytest.raises(Exception, match="plant.toml changed since the stored runs"):
        harness.open_store(sc2, tmp_path / "out", resume=True, fresh=False)
