"""Benchmarks (``loes-bench perf``): speed measured as ratios within one run, written to
``reports/perf.md``. The machine is shared and noisy, so every figure is a median of repeats and
every target is a ratio of two figures measured in the same run, or an absolute time with its
spread reported."""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import os
import platform
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from bench import scenario
from bench.identify import IDENTIFIERS, batch
from bench.identify.base import Settings
from bench.noise import add_noise, run_rng
from bench.record import Record
from bench.study import harness
from bench.study.prepare import prepare
from bench.study.store import Store

__all__ = ["run_perf", "IDENTIFY_TARGETS_MS", "WATCH_TARGETS", "BATCHED"]

ROOT = Path(__file__).resolve().parents[2]
# median ms per identification on the perf record (F-14 3-2-1-1, 10 % noise) each method must
# stay within; every registered identifier is timed, those without a target are listed as such
BATCHED = "czt-eem-oem, batched (chunks of 25)"
IDENTIFY_TARGETS_MS = {"czt-eem-oem": 1.5, "cifer-mil": 5.0, "time-oe": 20.0, BATCHED: 0.5}


# where each shipped method computes its standard errors (module, function looked up at call
# time): the time spent there is the covariance's share of the method's time
_COVARIANCE_FUNCTIONS = {
    "czt-eem-oem": (("bench.identify.covariance", "covariances"),),
    "time-oe": (("bench.identify.time_oe", "covariances"),),
    "fft-ls": (("bench.identify.fft_ls", "_noise_sandwich"),
               ("bench.identify.fft_ls", "_cluster_sandwich")),
    "cifer-mil": (("bench.identify.cifer_mil", "_covariance"),),
}


@contextlib.contextmanager
def _timed_covariance(method: str, spent: list):
    """Accumulate in ``spent[0]`` the seconds spent in ``method``'s covariance functions."""
    saved = []
    for module_name, name in _COVARIANCE_FUNCTIONS.get(method, ()):
        module = importlib.import_module(module_name)
        inner = getattr(module, name)

        def timed(*args, _inner=inner, **kwargs):
            t0 = time.perf_counter()
            try:
                return _inner(*args, **kwargs)
            finally:
                spent[0] += time.perf_counter() - t0

        saved.append((module, name, inner))
        setattr(module, name, timed)
    try:
        yield
    finally:
        for module, name, inner in saved:
            setattr(module, name, inner)


def _identify_ms(n_runs: int) -> dict:
    sc = scenario.load(ROOT / "scenarios" / "f14_3211.toml")
    case = next(c for c in sc.cases if c.params["noise.level"] == 0.1)
    prep = prepare(case, sc.base_dir)
    records = []
    for k in range(n_runs):
        u, y = add_noise(run_rng(sc.seed, case.record_key, k), prep.clean.inputs,
                         prep.clean.outputs, 0.1)
        records.append(Record(prep.time_s, u, y, prep.clean.hold))
    out = {}
    for name, fn in IDENTIFIERS.items():
        fn(records[0], Settings())  # warm caches (CZT plan, noise kernel)
        times, spent = [], [0.0]
        with _timed_covariance(name, spent):
            for rec in records:
                t0 = time.perf_counter()
                fn(rec, Settings())
                times.append(1e3 * (time.perf_counter() - t0))
        out[name] = {"median_ms": statistics.median(times),
                     "p90_ms": float(np.percentile(times, 90)), "runs": n_runs}
        if name in _COVARIANCE_FUNCTIONS:
            out[name]["covariance_share"] = 1e3 * spent[0] / sum(times)
            out[name]["covariance_ms_mean"] = 1e3 * spent[0] / n_runs
    out[BATCHED] = _batched_ms(records)
    return out


# watch (bench.stream): per update (re-fit, covariance, Level and probabilities, stop rule),
# per sample, and the whole loop against real time, on one core (issue #29)
WATCH_TARGETS = {"update_cpu_median_ms": 10.0, "sample_median_us": 50.0,
                 "realtime_factor_cpu": 30.0}


def _watch_timing() -> dict:
    """The watch loop on the perf record (F-14 3-2-1-1, 10 % noise, run 0) sampled at 50 Hz,
    an update every 0.5 s, Levels at the plant's flight condition."""
    from bench.stream.confidence import flight_condition_of, timing

    path = ROOT / "scenarios" / "f14_3211.toml"
    text = path.read_text()
    sc = scenario.loads(text.replace("rate_hz = 32.0", "rate_hz = 50.0"), path)
    case = next(c for c in sc.cases if c.params["noise.level"] == 0.1
                and c.identify["method"] == "czt-eem-oem")
    prep = prepare(case, sc.base_dir)
    u, y = add_noise(run_rng(sc.seed, case.record_key, 0), prep.clean.inputs,
                     prep.clean.outputs, 0.1)
    settings = dataclasses.replace(case.settings, end_terms="auto")
    return timing(Record(prep.time_s, u, y, prep.clean.hold), settings,
                  flight_condition=flight_condition_of(prep.plant))


def _batched_ms(records, chunk: int = 25) -> dict:
    """czt-eem-oem through :mod:`bench.identify.batch` in a study's chunks (``chunk`` runs):
    per-run time of each chunk, median and p90 over the chunks."""
    chunk = min(chunk, len(records))
    batch.identify_batch(records[:chunk], Settings())  # warm caches
    times = []
    for i in range(0, len(records) - chunk + 1, chunk):
        t0 = time.perf_counter()
        batch.identify_batch(records[i:i + chunk], Settings())
        times.append(1e3 * (time.perf_counter() - t0) / chunk)
    return {"median_ms": statistics.median(times), "p90_ms": float(np.percentile(times, 90)),
            "runs": chunk * len(times)}



def _study_seconds(path, seeds: int, workers: int, tmp: Path, store_runs=True) -> float:
    sc = path if isinstance(path, scenario.Scenario) else scenario.load(path)
    out = tmp / f"w{workers}-{seeds}-{time.monotonic_ns()}"
    store = harness.open_store(sc, out, resume=False, fresh=True)
    with store:
        return harness.run_study(sc, seeds, store, workers=workers)


def _bare_seconds(path: Path, seeds: int) -> float:
    """The same runs as a serial study, without the store (for the store's overhead)."""
    sc = scenario.load(path)
    t0 = time.perf_counter()
    for case in sc.cases:
        prep = prepare(case, sc.base_dir)
        for k in range(0, seeds, 25):  # the study's chunks
            harness.run_chunk(prep, sc.seed, list(range(k, min(k + 25, seeds))))
    return time.perf_counter() - t0


def _resume_seconds(path: Path, seeds: int, tmp: Path) -> tuple[float, float]:
    sc = scenario.load(path)
    out = tmp / "resume"
    with harness.open_store(sc, out, resume=False, fresh=True) as store:
        harness.run_study(sc, seeds, store)
    with Store.open_existing(out) as store:  # drop the last 10 % of every case's runs
        store._con.execute("DELETE FROM runs WHERE run_index >= ?", (int(0.9 * seeds),))
        store._con.commit()
    with harness.open_store(sc, out, resume=True, fresh=False) as store:
        t0 = time.perf_counter()
        harness.run_study(sc, seeds, store)
        resumed = time.perf_counter() - t0
    full = _study_seconds(path, seeds, 1, tmp)
    return resumed, full


_MODERATE_AT_500_FT = ('\n[turbulence]\nseverity = "moderate"\n'
                       "\n[plant.flight_condition]\naltitude_m = 152.4\n")


def _in_turbulence(path: Path, extra: str = _MODERATE_AT_500_FT) -> scenario.Scenario:
    """The scenario at ``path`` in moderate turbulence (a tf plant flown at 500 ft)."""
    return scenario.loads(path.read_text() + extra, path)


def _turbulence_run_cost(n_runs: int, jsbsim: bool) -> dict:
    """Median ``run_one`` time of a case in moderate turbulence against the same case calm,
    measured alternately in one process, and the median simulation time of the turbulent run."""
    plants = {"tf (F-14 3-2-1-1, 500 ft)": (ROOT / "scenarios" / "f14_3211.toml",
                                            _MODERATE_AT_500_FT)}
    if jsbsim:
        plants["jsbsim (F-16 3-2-1-1, 20 000 ft)"] = (
            ROOT / "scenarios" / "f16_3211.toml", '\n[turbulence]\nseverity = "moderate"\n')
    out = {}
    for name, (path, extra) in plants.items():
        calm_sc, turb_sc = scenario.load(path), _in_turbulence(path, extra)
        pick = next(i for i, c in enumerate(calm_sc.cases) if c.noise["level"] == 0.1
                    and c.identify["method"] == "czt-eem-oem")
        calm = prepare(calm_sc.cases[pick], calm_sc.base_dir)
        turb = prepare(turb_sc.cases[pick], turb_sc.base_dir)
        harness.run_one(turb, turb_sc.seed, 0)  # warm caches (discretisation, FDM)
        calm_ms, turb_ms, sim_ms = [], [], []
        for k in range(n_runs):
            for prep, sc, times in ((calm, calm_sc, calm_ms), (turb, turb_sc, turb_ms)):
                t0 = time.perf_counter()
                row = harness.run_one(prep, sc.seed, k)
                times.append(1e3 * (time.perf_counter() - t0))
            sim_ms.append(1e3 * row.extra.get("simulate_seconds", float("nan")))
        out[name] = {"calm_ms": statistics.median(calm_ms),
                     "turbulent_ms": statistics.median(turb_ms),
                     "simulate_ms": statistics.median(sim_ms), "runs": n_runs}
        out[name]["ratio"] = out[name]["turbulent_ms"] / out[name]["calm_ms"]
    return out


def _plant_benchmarks() -> dict:
    out = {}
    for kind in ("fmu", "jsbsim"):
        try:
            module = __import__(f"bench.plants.{kind}", fromlist=["benchmark"])
        except ImportError:
            continue
        if hasattr(module, "benchmark"):
            try:
                out[kind] = module.benchmark()
            except Exception as exc:  # a missing FMU build or JSBSim must not hide the rest
                out[kind] = {"error": f"{type(exc).__name__}: {exc}"}
    return out


def machine() -> dict:
    """The machine the figures were measured on, as it is (not as assumed): its cores, the
    processor, the Python, and the load averages over 1, 5 and 15 minutes when the run started
    (a load near or above the cores means other work shared them)."""
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    return {"cores": os.cpu_count(), "processor": platform.processor() or platform.machine(),
            "system": f"{platform.system()} {platform.release()}",
            "python": platform.python_version(),
            "load_average_1_5_15_min": list(load) if load else None}


def machine_text(m: dict) -> str:
    """One line of :func:`machine` for the report."""
    load = m.get("load_average_1_5_15_min")
    busy = ("" if not load else
            f"; load average {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} (1 / 5 / 15 min) "
            f"at the start: {'shared with other work' if load[0] >= 0.5 * m['cores'] else 'quiet'}")
    return (f"Machine: {m['cores']} cores ({m['processor']}, {m['system']}, Python "
            f"{m['python']}){busy}; ratios are measured within one run.")


def run_perf(out_path: Path, seeds: int = 100, quick: bool = False) -> dict:
    """Measure everything and write the Markdown report to ``out_path``."""
    here = machine()
    tmp = Path(tempfile.mkdtemp(prefix="loes-perf-"))
    table2 = ROOT / "scenarios" / "table2.toml"
    try:
        ident = _identify_ms(50 if quick else 300)
        watch = _watch_timing()
        serial = _study_seconds(table2, seeds, 1, tmp)
        parallel = _study_seconds(table2, seeds, 2, tmp)
        turbulent = _study_seconds(_in_turbulence(table2), seeds, 2, tmp)
        bare = _bare_seconds(table2, seeds)
        turb_cost = _turbulence_run_cost(20 if quick else 100, jsbsim=not quick)
        resumed, full = _resume_seconds(ROOT / "scenarios" / "f14_3211.toml",
                                        20 if quick else 100, tmp)
        plants = {} if quick else _plant_benchmarks()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    n_ids = 28 * seeds
    res = {
        "machine": here,
        "identify": ident,
        "table2": {"seeds": seeds, "identifications": n_ids, "serial_s": serial,
                   "parallel2_s": parallel, "ids_per_s_serial": n_ids / serial,
                   "ids_per_s_parallel2": n_ids / parallel,
                   "parallel_efficiency": serial / (2 * parallel),
                   "bare_serial_s": bare, "store_overhead": serial / bare - 1.0},
        "resume": {"resume_90pct_done_s": resumed, "full_s": full},
        "turbulence": {"run_cost": turb_cost, "table2_parallel2_s": turbulent,
                       "table2_ratio_to_calm": turbulent / parallel},
        "plants": plants,
        "watch": watch,
    }
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(_markdown(res))
    return res


def _markdown(r) -> str:
    t2 = r["table2"]
    lines = ["# Benchmarks (`loes-bench perf`)", "",
             machine_text(r["machine"]) if r.get("machine") else
             "Machine: not recorded with these figures.", "",
             "## Identification time, F-14 3-2-1-1 record (30 s, 32 samples/s, 10 % noise)", "",
             "| method | median ms | p90 ms | runs | target |", "|---|---|---|---|---|"]
    for name, d in r["identify"].items():
        limit = IDENTIFY_TARGETS_MS.get(name)
        target = ("none" if limit is None else f"<= {limit:g} ms median: "
                  + ("met" if d["median_ms"] <= limit else "NOT met"))
        lines.append(f"| {name} | {d['median_ms']:.2f} | {d['p90_ms']:.2f} | {d['runs']} | "
                     f"{target} |")
    shares = {k: d for k, d in r["identify"].items() if "covariance_share" in d}
    if shares:
        lines += ["", "## The standard errors' share of each method's time (same runs)", "",
                  "| method | covariance ms per identification (mean) | share of its time |",
                  "|---|---|---|"]
        lines += [f"| {k} | {d['covariance_ms_mean']:.2f} | {d['covariance_share']:.0%} |"
                  for k, d in shares.items()]
    eff = t2["parallel_efficiency"]
    lines += ["", f"## table2 scenario ({t2['identifications']} identifications: 2 inputs x 7 "
              f"levels x 2 methods x {t2['seeds']} seeds)", "",
              "| figure | value | target |", "|---|---|---|",
              f"| wall time, serial | {t2['serial_s']:.1f} s | <= 60 s |",
              f"| wall time, 2 workers | {t2['parallel2_s']:.1f} s | |",
              f"| identifications per second, serial | {t2['ids_per_s_serial']:.0f} | |",
              f"| identifications per second, 2 workers | {t2['ids_per_s_parallel2']:.0f} | |",
              f"| parallel efficiency (serial / (2 x parallel)) | {eff:.0%} | >= 80 % |",
              f"| store overhead (study / same runs without store - 1) | "
              f"{t2['store_overhead']:+.1%} | <= 5 % |",
              f"| resume of a study 90 % done (f14_3211) | {r['resume']['resume_90pct_done_s']:.2f}"
              f" s (full study {r['resume']['full_s']:.2f} s) | |"]
    lines += _watch_lines(r.get("watch"))
    tu = r.get("turbulence")
    if tu is not None:  # not measured by a partial run
        lines += ["", "## Turbulence: per-run cost (moderate, Dryden; `run_one`, 10 % noise, "
                  "czt-eem-oem)", "",
                  "A calm case simulates its plant once and adds each run's noise; in turbulence "
                  "every run simulates the plant through its own gusts (warm-up included). Calm "
                  "and turbulent runs measured alternately in one process.", "",
                  "| plant | calm ms/run | turbulent ms/run | ratio | of which simulation ms "
                  "| runs |",
                  "|---|---|---|---|---|---|"]
        for name, d in tu["run_cost"].items():
            lines.append(f"| {name} | {d['calm_ms']:.2f} | {d['turbulent_ms']:.2f} | "
                         f"{d['ratio']:.1f}x | {d['simulate_ms']:.2f} | {d['runs']} |")
        lines += ["", f"## table2 scenario in moderate turbulence ({t2['identifications']} "
                  "identifications, F-14 at 500 ft, every run its own gusts)", "",
                  "| figure | value |", "|---|---|",
                  f"| wall time, 2 workers | {tu['table2_parallel2_s']:.1f} s |",
                  f"| ratio to the calm study on 2 workers, same run | "
                  f"{tu['table2_ratio_to_calm']:.2f}x |"]
    targets = {
        "fmu": "target: the FMU at least 100x real time (cs_sim_s_per_wall_s, Co-Simulation); "
               "ratio = bench simulate() / bare FMPy step loop, same run",
        "jsbsim": "target: simulate() with the bench's per-step work at least 80 % of a bare "
                  "fdm.run() loop (ratio), same run",
    }
    for kind, d in r.get("plants", {}).items():
        lines += ["", f"## {kind} plant", "", targets.get(kind, ""), ""]
        lines += [f"- {k}: {v:.4g}" if isinstance(v, float) else f"- {k}: {v}"
                  for k, v in d.items()]
    return "\n".join(lines) + "\n"


def _watch_lines(w) -> list[str]:
    """The watch section (none where a partial run did not measure it)."""
    if w is None:
        return []

    def met(key, value, fmt, better="<="):
        limit = WATCH_TARGETS[key]
        ok = value <= limit if better == "<=" else value >= limit
        return f"| {fmt.format(value)} | {better} {limit:g}: {'met' if ok else 'NOT met'} |"

    return ["", f"## watch: streaming identification, F-14 3-2-1-1 at {w['rate_hz']:.0f} Hz, an "
            f"update every 0.5 s ({w['updates']} updates, {w['samples']} samples, Levels with "
            f"{w['level_draws']} draws)", "",
            "CPU time of this process (one core; the wall figures carry the other processes' "
            "load).", "",
            "| figure | value | target |", "|---|---|---|",
            "| per update, median CPU ms (re-fit, covariance, Level and probabilities) "
            + met("update_cpu_median_ms", w["update_cpu_median_ms"], "{:.2f}"),
            f"| per update, median / p90 wall ms | {w['update_median_ms']:.2f} / "
            f"{w['update_p90_ms']:.2f} | |",
            "| per sample, median wall us " + met("sample_median_us", w["sample_median_us"],
                                                 "{:.1f}"),
            "| real time / CPU time of the whole loop "
            + met("realtime_factor_cpu", w["realtime_factor_cpu"], "{:.1f}x", ">="),
            f"| real time / wall time | {w['realtime_factor']:.1f}x | |"]
