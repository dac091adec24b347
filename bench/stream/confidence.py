"""Streaming studies: the watch loop's cost, and time-to-confidence with its honesty.

- :func:`timing`: per-update (re-fit, covariance, Level and probabilities, stop rule) and
  per-sample cost of :class:`bench.stream.watch.Watch` on one record, and how many times
  faster than real time the whole loop runs on one core.
- :func:`time_to_confidence`: for one case of a scenario (its plant, input and noise), the
  seconds of manoeuvre until the stop rule fires, over seeded Monte Carlo runs; for each run
  that fires, whether each quantity's 95 % interval at that moment covers the noise-free
  estimate of the same record length (the same identifier on the clean record's first as many
  samples: what the manoeuvre so far can tell at best). Runs that never fire are counted.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from bench.identify import czt_eem_oem
from bench.identify.base import Settings
from bench.noise import add_noise, run_rng
from bench.record import Record
from bench.stream.stop import Z95, StopRule, default_targets
from bench.stream.watch import Watch

__all__ = ["timing", "time_to_confidence", "coverage_at_end", "flight_condition_of", "COVERED"]

COVERED = tuple(default_targets())  # the quantities the default stop rule judges


def flight_condition_of(plant) -> dict | None:
    """The Level's flight condition of a plant (its ``[flight_condition]``), or None without a
    category."""
    fc = plant.flight_condition
    if fc.category is None:
        return None
    return {"category": fc.category, "class": fc.aircraft_class,
            "n_alpha_g_per_rad": fc.n_alpha_g_per_rad, "airspeed_m_s": fc.airspeed_m_s,
            "altitude_m": fc.altitude_m}


def timing(record: Record, settings: Settings, every_s: float = 0.5,
           flight_condition: dict | None = None, draws: int | None = None) -> dict:
    """Cost of the watch loop over ``record`` (module docstring), one core, no waiting."""
    from bench.stream.watch import LEVEL_DRAWS

    loop = Watch(settings, record.dt, record.hold, every_s, flight_condition,
                 draws=draws or LEVEL_DRAWS)
    updates, update_cpu, samples_s = [], [], []
    t_start, cpu_start = time.perf_counter(), time.process_time()
    for t, u, y in zip(record.time_s, record.inputs, record.outputs, strict=True):
        t0 = time.perf_counter()
        loop.ident.push(u, y)
        samples_s.append(time.perf_counter() - t0)
        if loop.ident.count % loop.every_n == 0:
            c0 = time.process_time()
            updates.append(loop.update(float(t)).compute_s)
            update_cpu.append(time.process_time() - c0)
    wall, cpu = time.perf_counter() - t_start, time.process_time() - cpu_start
    return {"samples": len(record.time_s), "rate_hz": 1.0 / record.dt, "updates": len(updates),
            "update_median_ms": 1e3 * statistics.median(updates),
            "update_p90_ms": 1e3 * float(np.percentile(updates, 90)),
            "update_cpu_median_ms": 1e3 * statistics.median(update_cpu),
            "sample_median_us": 1e6 * statistics.median(samples_s),
            "sample_p90_us": 1e6 * float(np.percentile(samples_s, 90)),
            "wall_s": wall, "cpu_s": cpu, "realtime_factor": record.duration_s / wall,
            "realtime_factor_cpu": record.duration_s / cpu,
            "level_draws": loop.draws, "levels": flight_condition is not None}


def _clean_estimates(clean: Record, settings: Settings, ends: list[int]) -> dict[int, dict]:
    """The noise-free estimate of each record length ``n`` in ``ends`` (batch czt-eem-oem)."""
    out = {}
    for n in sorted(set(ends)):
        prefix = Record(clean.time_s[:n], clean.inputs[:n], clean.outputs[:n], clean.hold)
        out[n] = czt_eem_oem.identify(prefix, settings).params
    return out


def time_to_confidence(prep, settings: Settings, seeds: int, study_seed: int, *,
                       every_s: float = 0.5, rule_factory=StopRule,
                       flight_condition: dict | None = None, draws: int = 100) -> dict:
    """Time-to-confidence of one prepared case (:func:`bench.study.prepare.prepare`) over
    ``seeds`` Monte Carlo runs (module docstring); noise as the case's ``[noise] level``, each
    run's generator :func:`bench.noise.run_rng` of ``study_seed``, the case and the run.

    Returns ``{"runs", "fired", "never", "seconds" (per fired run), "median_s", "p90_s",
    "coverage" ({quantity: share of fired runs whose 95 % interval covers the clean estimate}),
    "rule"}``.
    """
    case = prep.case
    level = float(case.noise["level"])
    clean = Record(prep.time_s, prep.clean.inputs, prep.clean.outputs, prep.clean.hold)
    fired = []   # (run, t_s, n_samples, estimate, std_error)
    for k in range(seeds):
        u, y = add_noise(run_rng(study_seed, case.record_key, k), prep.clean.inputs,
                         prep.clean.outputs, level)
        loop = Watch(settings, clean.dt, clean.hold, every_s, flight_condition,
                     rule_factory(), draws)
        for n, (t, uk, yk) in enumerate(zip(prep.time_s, u, y, strict=True), start=1):
            update = loop.push(uk, yk, float(t))
            if update is not None and update.enough:
                fired.append((k, float(t), n, update.estimate, update.std_error))
                break
    clean_at = _clean_estimates(clean, settings, [f[2] for f in fired])
    coverage = {}
    for q in COVERED:
        hits = [abs(est[q] - clean_at[n][q]) <= Z95 * se[q] for _, _, n, est, se in fired]
        coverage[q] = float(np.mean(hits)) if hits else None
    seconds = [f[1] - float(prep.time_s[0]) for f in fired]
    return {"runs": seeds, "fired": len(fired), "never": seeds - len(fired),
            "seconds": seconds,
            "median_s": statistics.median(seconds) if seconds else None,
            "p90_s": float(np.percentile(seconds, 90)) if seconds else None,
            "coverage": coverage, "noise_level": level}


def coverage_at_end(prep, settings: Settings, seeds: int, study_seed: int) -> dict:
    """The same runs as :func:`time_to_confidence`, each identified once on its whole record
    (batch czt-eem-oem): the share whose 95 % interval of each quantity covers the noise-free
    estimate of the whole record. Beside the stop rule's coverage it tells a miscalibrated
    standard error from the optional-stopping bias of a rule that fires when the standard
    error happens to be small."""
    case = prep.case
    level = float(case.noise["level"])
    clean = Record(prep.time_s, prep.clean.inputs, prep.clean.outputs, prep.clean.hold)
    truth = czt_eem_oem.identify(clean, settings).params
    hits = {q: [] for q in COVERED}
    for k in range(seeds):
        u, y = add_noise(run_rng(study_seed, case.record_key, k), prep.clean.inputs,
                         prep.clean.outputs, level)
        est = czt_eem_oem.identify(Record(prep.time_s, u, y, clean.hold), settings)
        for q in COVERED:
            hits[q].append(abs(est.params[q] - truth[q]) <= Z95 * est.std_error[q])
    return {"runs": seeds, "coverage": {q: float(np.mean(h)) for q, h in hits.items()}}
