"""Running a study: cases x Monte Carlo seeds, serially, in a process pool or on Dask.

A run is a pure function of ``(scenario, case, run_index)``: its noise comes from
``bench.noise.run_rng(seed, case.record_key, run_index)``, never from worker order, so a serial
and a parallel study give identical numbers bit for bit. Finished runs go to the study's
:class:`~bench.study.store.Store` as they arrive; ``resume`` skips the runs already stored.
Each run's estimate is judged by the bench's acceptance rule (:mod:`bench.score.acceptance`)
and stored as a :class:`~bench.study.store.RunResult`, refused or not, with its reason.
What the runs of a case share comes from :mod:`bench.study.prepare`; the statistics from
:mod:`bench.score.stats`; the result document from :mod:`bench.study.results`.

Turbulence. A calm case simulates its plant once (the prepared clean record) and adds each run's
noise to it. A case in turbulence (``[turbulence] severity`` other than ``"none"``) simulates the
plant in every run, in the worker that runs it, with its own realisation
``Turbulence(severity, seed)``: the gust seed is drawn by ``bench.turbulence.draw_seed`` from a
child of the run's ``SeedSequence`` (``Generator.spawn``), not from the run generator itself, so
the noise draws are exactly a calm run's, and run k of a record has the same gust seed and the
same unit noise at every severity (common random numbers). Workers build the plant from the
case's plant table once per process (``bench.study.prepare.plant_for``); the main process never
simulates per run. Noise levels stay relative to the calm record's RMS: a sensor's noise does
not change with the weather.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, CancelledError, ProcessPoolExecutor, wait
from pathlib import Path

import numpy as np

from bench import forms, plants
from bench import identify as identifiers
from bench.errors import BenchError
from bench.identify import batch, reference
from bench.noise import Sensor, measure, measure_record, run_rng
from bench.pilot import STEPPED_KINDS, closed_loop, flown_by
from bench.record import Record
from bench.rest import end_of_record
from bench.score import acceptance
from bench.score.n_alpha import flight_condition_doc, slope_n_alpha
from bench.study.prepare import NO_CRLB_IN_TURBULENCE, Prepared, plant_for, prepare_all
from bench.study.results import provenance
from bench.study.store import SCHEMA_VERSION, SIMULATION, STORE_NAME, RunResult, Store, StoreError
from bench.study.workers import (
    blas_threads,
    numeric_versions,
    one_blas_thread,
    unreadable,
    version_mismatch,
)
from bench.turbulence import Turbulence, draw_seed, gust_history

__all__ = ["run_one", "run_chunk", "run_study", "open_store", "check_scheduler", "default_workers",
           "measured_n_alpha"]


def _flown(prep: Prepared, rng: np.random.Generator):
    """The run's noise-free record: the prepared one when calm and open loop; else the plant
    flown through the run's own gust realisation and/or by the pilot with the scenario's input
    as the excitation (tf plants closed exactly, ``bench.pilot.closed_loop``; JSBSim and FMU
    plants step the pilot in their own loop in their own turbulence, ``bench.pilot.flown_by``).
    The gust seed is the first child of the run's ``SeedSequence`` and the pilot's remnant the
    next (``Generator.spawn``), so the sensors' draws stay a calm open-loop run's."""
    case = prep.case
    if case.calm and prep.pilot is None:
        return prep.clean
    gust_seed = None if case.calm else draw_seed(rng.spawn(1)[0])
    if prep.pilot is None:
        turbulence = Turbulence(case.turbulence["severity"], gust_seed)
        return plant_for(prep).simulate(prep.time_s, prep.clean.inputs, turbulence=turbulence)
    plant, gust = plant_for(prep), {}
    if case.plant.get("kind") in STEPPED_KINDS:  # the plant's own loop steps the pilot
        turbulence = None if gust_seed is None else Turbulence(case.turbulence["severity"],
                                                               gust_seed)
        return flown_by(plant, prep.pilot, prep.time_s, prep.clean.inputs, rng=rng.spawn(1)[0],
                        turbulence=turbulence)
    if gust_seed is not None:
        fc = plant.flight_condition
        gust = {"gust_m_s": gust_history(case.turbulence["severity"], fc.altitude_m,
                                         fc.airspeed_m_s, prep.time_s,
                                         np.random.default_rng(gust_seed)),
                "gust_num": plant.gust_num, "gust_den": plant.gust_den}
    return closed_loop(plant, prep.pilot, prep.time_s, prep.clean.inputs, rng=rng.spawn(1)[0],
                       **gust)


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _measured(rng: np.random.Generator, prep: Prepared, sim) -> Record:
    """The run's measured record through the case's sensors (``bench.noise.measure_record``):
    the one place its noise is drawn. Relative levels are relative to the calm open-loop
    record's RMS, so a record flown in turbulence or by a pilot gets the calm one's noise std.
    The record carries the excitation (open loop: the clean stick) and a pilot loop's own
    channels; a stick behind an anti-alias filter is no longer held (``hold = "none"``)."""
    output, stick = prep.case.sensors
    if sim is not prep.clean:
        output = _rescaled(output, prep.clean.outputs, sim.outputs)
        stick = _rescaled(stick, prep.clean.inputs, sim.inputs)
    dt = float(prep.time_s[1] - prep.time_s[0])
    if np.ndim(sim.outputs) > 1:  # several outputs: each its own draws, in order, then the stick
        y = np.column_stack([measure(rng, col, dt, output, hold="none")
                             for col in np.asarray(sim.outputs).T])
        u = measure(rng, sim.inputs, dt, stick or Sensor(), hold=sim.hold)
    else:
        u, y = measure_record(rng, sim.inputs, sim.outputs, dt, output, stick, hold=sim.hold)
    hold = "none" if stick is not None and stick.anti_alias_hz is not None else sim.hold
    channels = sim.channels if prep.pilot is not None else {
        reference.EXCITATION: prep.clean.inputs}
    return Record(prep.time_s, u, y, hold, channels=channels,
                  output_names=tuple(prep.case.plant.get("outputs") or ()))


_J_ROUNDING = 1e-9  # a MIL-STD-1797A J (dB^2 and deg^2 terms) this small is a perfect match


def _rescaled(sensor, calm, flown):
    """``sensor`` with its relative level referred to the calm record's RMS."""
    if sensor is None or sensor.level == 0:
        return sensor
    calm_rms, flown_rms = _rms(calm), _rms(flown)
    if flown_rms <= 0:
        return sensor
    return dataclasses.replace(sensor, level=sensor.level * calm_rms / flown_rms)


def _identify(record: Record, case):
    """The case's identifier on the record, direct or relative to the excitation."""
    identifier = identifiers.get(case.identify["method"])
    if case.identify[reference.REFERENCE_PARAM.name] == "excitation":
        return reference.identify(record, case.settings, identifier=identifier)
    return identifier(record, case.settings)


def run_one(prep: Prepared, seed: int, run_index: int) -> RunResult:
    """One identification of one noisy record (flown in its own turbulence when the case has
    any), judged by the bench's acceptance rule (:func:`bench.score.acceptance.judge`).

    Never raises for a run: a failed simulation (:class:`~bench.errors.BenchError` from the
    plant) is a failed run with its reason (``failure = "simulation"``); a documented failure
    of the identifier (a :class:`~bench.errors.BenchError`, or an estimate it marks not
    converged) is ``identifier_failed``; any other exception inside the identifier (a
    ``ValueError``, ``TypeError``, ``IndexError``... of its code; numpy's ``LinAlgError`` too,
    which a shipped identifier catches and reports itself) is a ``bug``, stored with its
    traceback. A refused estimate keeps its values.
    """
    steps = _run_steps(prep, seed, run_index)
    try:
        record = next(steps)
    except StopIteration as done:  # the simulation failed
        return done.value
    t0 = time.perf_counter()
    try:
        est = _identify(record, prep.case)
    except Exception as exc:  # noqa: BLE001 - handed back to the run's own except clause
        return _ended(steps, exc, time.perf_counter() - t0)
    return _ended(steps, (est, time.perf_counter() - t0))


def run_chunk(prep: Prepared, seed: int, run_indices) -> list[RunResult]:
    """``[run_one(prep, seed, k) for k in run_indices]``, the identifications batched where
    the case's method has a batch (:mod:`bench.identify.batch`): the same results but for
    ``seconds`` (each run's share of the batch) and rounding (the batch's docstring)."""
    case = prep.case
    if (case.identify[reference.REFERENCE_PARAM.name] != "input"
            or not batch.batchable(case.settings, case.identify["method"])
            or len(run_indices) < 2):
        return [run_one(prep, seed, k) for k in run_indices]
    rows, steps, records = {}, {}, {}
    for k in run_indices:
        gen = _run_steps(prep, seed, k)
        try:
            records[k] = next(gen)
            steps[k] = gen
        except StopIteration as done:
            rows[k] = done.value
    t0 = time.perf_counter()
    results = batch.identify_batch(list(records.values()), case.settings)
    share = (time.perf_counter() - t0) / max(1, len(records))
    for k, res in zip(records, results, strict=True):
        rows[k] = _ended(steps[k], res if isinstance(res, Exception) else (res, share), share)
    return [rows[k] for k in run_indices]


def _ended(steps, sent, seconds=0.0) -> RunResult:
    """The row of a run whose identification gave ``sent``: ``(estimate, seconds)``, or the
    exception it raised (thrown into the run's steps, whose except clause makes the row)."""
    try:
        if isinstance(sent, BaseException):
            steps.throw(sent)
        else:
            steps.send(sent)
    except StopIteration as done:
        return done.value
    raise RuntimeError("a run's steps yield once")  # a bug: the generator below yields once


def _run_steps(prep: Prepared, seed: int, run_index: int):
    """The steps of :func:`run_one` around its identification: yields the run's record and
    receives ``(estimate, seconds)`` (or the identification's exception, thrown in); returns
    the run's result."""
    case = prep.case
    rng = run_rng(seed, case.record_key, run_index)
    method = case.identify["method"]
    result = RunResult(case.index, run_index, method)
    t0 = time.perf_counter()
    try:
        sim = _flown(prep, rng)
    except BenchError as exc:
        return dataclasses.replace(result, failure=SIMULATION,
                                   reason=f"failed: simulation: {exc}",
                                   seconds=time.perf_counter() - t0)
    flown_s = time.perf_counter() - t0
    record = _measured(rng, prep, sim)
    t0 = time.perf_counter()
    try:
        est, seconds = yield record
        result = _judged(result, est, prep, record, seconds)
    except BenchError as exc:
        decision = acceptance.failure(acceptance.IDENTIFIER_FAILED, exc)
        return dataclasses.replace(result, refusal=decision.refusal, reason=f"failed: {exc}",
                                   refusal_detail=decision.detail,
                                   failure=acceptance.IDENTIFIER_FAILED,
                                   seconds=time.perf_counter() - t0)
    except Exception as exc:  # noqa: BLE001 - an undocumented exception is a bug: kept, loud
        decision = acceptance.failure(acceptance.BUG, f"{type(exc).__name__}: {exc}")
        return dataclasses.replace(result, refusal=decision.refusal,
                                   refusal_detail=decision.detail, failure=acceptance.BUG,
                                   reason=f"failed: bug: {decision.detail}",
                                   traceback=traceback.format_exc(),
                                   seconds=time.perf_counter() - t0)
    if not case.calm:
        result.extra["simulate_seconds"] = flown_s
    return result


def _judged(result: RunResult, est, prep: Prepared, record: Record, seconds) -> RunResult:
    """``result`` filled from the estimate and the bench's decision on it."""
    case = prep.case
    doc = est.to_dict()
    decision = acceptance.judge(est, tau_max_s=case.settings.tau_max_s,
                                record_s=record.duration_s, band_rad_s=case.settings.band_rad_s)
    extra = {k: v for k, v in doc.items()
             if k not in ("estimate", "std_error", "schema_version", "method", "band_rad_s",
                          "converged", "reason", "cost", "iterations")}
    extra["identifier_converged"] = bool(est.converged)
    if np.all(np.isfinite(est.theta)):
        # fit quality beside parameter error: MIL-STD J against the plant's response
        fit_j = forms.get(est.form).mil_std_cost(est.theta, prep.truth_omega,
                                                 prep.truth_response)
        extra["fit_cost_J"] = fit_j
        # no ratio to a truth that matches to rounding (a plant that is itself the form)
        extra["fit_cost_ratio"] = (fit_j / prep.truth.cost
                                   if prep.truth.cost > _J_ROUNDING else None)
    failed = decision.refusal == acceptance.IDENTIFIER_FAILED
    return dataclasses.replace(
        result, accepted=decision.accepted, refusal=decision.refusal,
        refusal_detail=decision.detail, identifier_converged=bool(est.converged),
        failure=acceptance.IDENTIFIER_FAILED if failed else None, reason=str(est.reason),
        estimate=doc["estimate"], std_error=doc["std_error"], cost=est.cost,
        iterations=est.iterations, seconds=seconds, extra=extra)


# Workers get every case's prepared data from the main process (clean record, truth, bound),
# without the plant object unless a pilot flies it in every run; the truth fits are done once.
_WORKER: dict = {}


def _lean(preps: dict) -> dict:
    """Stepped plants (JSBSim, FMU) are rebuilt in each worker (``plant_for``): an FMU
    instance does not travel, and a JSBSim FDM is loaded per process anyway."""
    return {i: p if p.pilot is not None and p.case.plant.get("kind") not in STEPPED_KINDS
            else dataclasses.replace(p, plant=None) for i, p in preps.items()}


def _worker_init(preps, seed):
    _die_with_parent()
    _WORKER["preps"], _WORKER["seed"] = preps, seed


def _die_with_parent():
    """A study killed with SIGKILL must not leave its workers behind (Linux: PR_SET_PDEATHSIG)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGTERM))
    except (OSError, AttributeError):
        pass


def _chunk(preps, seed, case_index: int, run_indices: list[int]) -> tuple[list[RunResult], int]:
    """Runs of one case with one BLAS thread wherever the task runs (``bench.study.workers``),
    batched where the method has a batch (:func:`run_chunk`): their results, and the thread
    count they had (the store's ``blas_threads`` says so)."""
    with one_blas_thread():
        return run_chunk(preps[case_index], seed, run_indices), blas_threads()


def _worker_chunk(case_index: int, run_indices: list[int]) -> tuple[list[RunResult], int]:
    return _chunk(_WORKER["preps"], _WORKER["seed"], case_index, run_indices)


class _Collector:
    """Writes each finished chunk to the store as it arrives (one transaction: a run is either
    stored whole or not at all), counts it on the progress bar, and notes the tasks' largest
    BLAS thread count."""

    def __init__(self, store: Store, bar):
        self.store, self.bar, self.threads, self.stored = store, bar, 0, 0

    def __call__(self, result: tuple[list[RunResult], int]):
        rows, threads = result
        self.store.put_runs(rows)
        self.threads, self.stored = max(self.threads, threads), self.stored + len(rows)
        if self.bar:
            self.bar.update(len(rows))


def _chunks(todo: dict[int, list[int]], size: int):
    for case_index, ks in todo.items():
        for i in range(0, len(ks), size):
            yield case_index, ks[i:i + size]


def _stored_params(case) -> dict:
    """The case's varied keys, plus the resolved noise level and method every report needs
    (whether the matrix varies them, a group sets them, or the scenario fixes them), and the
    turbulence severity when there is any."""
    out = {**case.params, "noise.level": float(case.noise["level"]),
           "identify.method": case.identify["method"]}
    if not case.calm:
        out["turbulence.severity"] = case.turbulence["severity"]
    return out


def measured_n_alpha(channels: dict, names: dict | None = None) -> float | None:
    """n/alpha (g/rad) from a record's own nz and alpha channels: the least-squares slope of
    the nz perturbation on the alpha perturbation (MIL-STD-1797A 4.2.1.2 allows n/alpha from
    measured normal load factor and angle of attack).

    ``names`` maps the roles ``nz`` and ``alpha`` to channel names (a plant kind's ``CHANNELS``,
    ``bench.plants``); by default the names any registered plant kind declares are tried.
    """
    candidates = [names] if names is not None else _declared_channels()
    for named in candidates:
        nz_name, alpha_name = named.get("nz"), named.get("alpha")
        if nz_name in channels and alpha_name in channels:
            nz, alpha = channels[nz_name], channels[alpha_name]
            if float(np.ptp(np.asarray(alpha, dtype=float))) > 0:
                return slope_n_alpha(nz, alpha)
    return None


def _declared_channels() -> list[dict]:
    out = []
    for name in plants.PLANT_KINDS:
        try:
            out.append(plants.kind(name).channels)
        except BenchError:
            continue
    return out


def _case_info(prep: Prepared) -> dict:
    fc_doc = flight_condition_doc(prep.plant)
    kind = plants.kind(prep.case.plant["kind"])
    if fc_doc is not None and kind.channels:  # for comparison only: not the standard's n/alpha
        fc_doc["n_alpha_record_slope_g_per_rad"] = measured_n_alpha(prep.clean.channels,
                                                                    kind.channels)
    info = {"truth_complex_ls": prep.truth_cls.to_dict(), "clean_info": prep.clean.info,
            "label": prep.case.label, "plant_kind": prep.case.plant.get("kind"),
            "crlb": prep.crlb, "crlb_band": prep.crlb_band,
            "flight_condition": fc_doc,
            "rest_at_end": end_of_record(prep.time_s, prep.clean.outputs,
                                         prep.case.settings.band_rad_s[0])}
    if not prep.case.calm:
        info["crlb_note"] = NO_CRLB_IN_TURBULENCE
    return info


def _by_output(case, key, rows) -> dict:
    """Stored arrays of one output (``key``) or several: the first output under ``key`` (what
    reports read), each further one under ``key_NAME`` (``[plant] outputs``)."""
    rows = np.asarray(rows)
    if rows.ndim == 1:
        return {key: rows}
    names = case.plant["outputs"]
    return {key: rows[0], **{f"{key}_{n}": r for n, r in zip(names[1:], rows[1:], strict=True)}}


def open_store(sc, out_dir: Path, resume: bool, fresh: bool) -> Store:
    """The study's store, checked to belong to this scenario."""
    path = Path(out_dir) / STORE_NAME
    if path.exists() and fresh:
        for suffix in ("", "-wal", "-shm"):
            Path(str(path) + suffix).unlink(missing_ok=True)
    existed = path.exists()
    store = Store(path)
    meta = store.meta()
    if existed and meta:
        if meta.get("scenario_digest") != sc.digest or meta.get("schema_version") != SCHEMA_VERSION:
            store.close()
            raise StoreError(f"{path}: holds results of another study or schema "
                             f"({meta.get('scenario')}, digest {meta.get('scenario_digest')}); "
                             "use another --out or --fresh")
        if not resume and store.done():
            store.close()
            raise StoreError(f"{path}: holds finished runs of this study; pass --resume to "
                             "continue it or --fresh to start over")
        changed = [f for f, d in sc.file_digests().items()
                   if meta.get("files", {}).get(f) not in (None, d)]
        if changed:
            store.close()
            raise StoreError(f"{path}: {changed[0]} changed since the stored runs were made; "
                             "they would not be comparable: use --fresh or another --out")
    store.set_meta({"schema_version": SCHEMA_VERSION, "scenario": sc.name,
                    "files": sc.file_digests(),
                    "scenario_path": str(sc.path), "scenario_digest": sc.digest,
                    "seed": sc.seed, "report": sc.report, "description": sc.description,
                    "verdict": sc.verdict,
                    "provenance": provenance()})
    return store


def run_study(sc, seeds: int, store: Store, workers: int = 1, progress=None,
              chunk_size: int = 25, dask_address: str | None = None,
              preps: dict | None = None) -> float:
    """Run every case x seed not yet in ``store``; returns the wall time in seconds.

    ``workers > 1`` runs chunks in a process pool; ``dask_address`` sends them to a Dask
    distributed scheduler instead. Either way the main process writes each finished chunk to the
    store as it arrives, and the numbers equal a serial run's bit for bit.
    """
    t0 = time.perf_counter()
    store.set_meta({"seeds": seeds})
    done = store.done()
    preps = preps if preps is not None else prepare_all(sc)
    for case in sc.cases:
        prep = preps[case.index]
        store.put_case(case.index, case.label, _stored_params(case), case.record_key,
                       prep.truth.to_dict(), _case_info(prep))
        store.put_arrays(f"record/{case.record_key}", {
            "time_s": prep.time_s, "inputs": prep.clean.inputs,
            **_by_output(case, "outputs", np.asarray(prep.clean.outputs).T)})
        store.put_arrays(f"plant/{case.index}", {
            "omega_rad_s": prep.truth_omega,
            **_by_output(case, "re", prep.truth_response.real),
            **_by_output(case, "im", prep.truth_response.imag)})
        if prep.bandwidth_omega is not None:
            store.put_arrays(f"plant_bandwidth/{case.index}", {
                "omega_rad_s": prep.bandwidth_omega, "re": prep.bandwidth_response.real,
                "im": prep.bandwidth_response.imag})
    todo = {c.index: [k for k in range(seeds) if (c.index, k) not in done] for c in sc.cases}
    todo = {c: ks for c, ks in todo.items() if ks}
    total = sum(len(ks) for ks in todo.values())
    bar = progress(total) if progress else None
    collect = _Collector(store, bar)
    try:
        if dask_address:
            _run_dask(sc, _lean(preps), todo, dask_address, chunk_size, collect)
        elif workers <= 1:
            for case_index, ks in _chunks(todo, chunk_size):
                collect(_chunk(preps, sc.seed, case_index, ks))
        else:
            _run_parallel(sc, _lean(preps), todo, workers, chunk_size, collect)
    finally:
        if bar:
            bar.close()
        if collect.stored:
            store.set_meta({"blas_threads": collect.threads})
    return time.perf_counter() - t0


def check_scheduler(address: str) -> None:
    """Fail early (before a store is written) when the Dask scheduler cannot be reached."""
    try:
        from distributed import Client
    except ImportError:
        raise BenchError("--dask: the dask extra is not installed (pip install "
                         "'loes-bench[dask]')") from None
    try:
        Client(address, timeout="10s").close()
    except (OSError, TimeoutError) as exc:
        raise BenchError(f"--dask {address}: cannot reach the scheduler ({exc})") from None


def _check_workers(client, address: str, files) -> None:
    """Before the first run: every worker has the client's numeric versions and can read every
    file the cases need (``bench.study.workers``); else one line naming the worker."""
    here = numeric_versions()
    for worker, theirs in sorted(client.run(numeric_versions).items()):
        mismatch = version_mismatch(here, theirs)
        if mismatch:
            raise BenchError(f"--dask {address}: worker {worker} has {mismatch}: its runs "
                             "would not be this study's numbers; install the same versions")
    paths = [str(f) for f in files]
    for worker, problem in sorted(client.run(unreadable, paths).items()):
        if problem:
            raise BenchError(f"--dask {address}: worker {worker} cannot read {problem}; the "
                             "scenario's files must be at the same absolute paths on every "
                             "worker (a shared file system)")


def _run_dask(sc, preps, todo, address, chunk_size, collect):
    """The chunks on a Dask scheduler. A worker lost mid-study loses nothing: the scheduler
    runs its tasks elsewhere, and a run stored twice is kept once (the store's primary key).
    A scheduler lost ends the study with one line; the stored runs stay (``--resume``)."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise BenchError("--dask: the dask extra is not installed (pip install "
                         "'loes-bench[dask]')") from None
    try:
        client = Client(address, timeout="20s")
    except OSError as exc:
        raise BenchError(f"--dask {address}: cannot reach the scheduler ({exc})") from None
    with client:
        _check_workers(client, address, sc.files())
        preps_future = client.scatter(preps, broadcast=True)
        futures = [client.submit(_chunk, preps_future, sc.seed, c, ks, pure=False)
                   for c, ks in _chunks(todo, chunk_size)]
        try:
            for fut in as_completed(futures):
                collect(fut.result())
        except (CancelledError, OSError, TimeoutError) as exc:
            if client.status == "running":
                raise
            raise BenchError(f"--dask {address}: lost the scheduler ({type(exc).__name__}) "
                             f"after {collect.stored} runs of this session were stored; "
                             "continue with --resume") from None


def _run_parallel(sc, preps, todo, workers, chunk_size, collect):
    with ProcessPoolExecutor(max_workers=workers, initializer=_worker_init,
                             initargs=(preps, sc.seed)) as pool:
        pending = {pool.submit(_worker_chunk, c, ks) for c, ks in _chunks(todo, chunk_size)}
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    collect(fut.result())
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise


def default_workers() -> int:
    """The CPUs this process may run on (its affinity): ``run``'s default ``--workers``."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else (os.cpu_count() or 1))
