"""``loes-bench watch``: the LOES, its error bars, its Level and the stop rule while the record
grows.

Samples come from a record replayed at ``speed`` times real time (every format ``identify``
reads, read and trimmed as ``identify`` does) or from CSV lines on standard input (a header
naming the columns, then one sample a line, as they arrive). Every ``every_s`` seconds of
record time the streaming identifier (:mod:`bench.identify.streaming`) re-fits the LOES; the
update's standard errors, its Level and their probabilities
(:func:`bench.score.level_uncertainty.level_probabilities` with ``draws`` draws, where a flight
condition is given) and the stop rule (:mod:`bench.stream.stop`) make one line of text or one
JSON document. After the last sample a final update (``final``: the batch minimum) closes the
stream.

Bad samples (standard input; a file is checked when read). Each is reported in one line on
standard error:

- a value that is not a finite number: the stream stops there (the transforms on a uniform grid
  cannot bridge a missing sample); the final update is of the samples before it;
- a time at or before the previous sample's: the sample is dropped and the stream goes on (a
  repeated or out-of-order line);
- a gap (a time step more than 1.5 sample intervals): the stream stops as for a NaN.

A stream that stopped at a bad sample ends with exit code 1, otherwise 0.
"""

from __future__ import annotations

import csv
import math
import sys
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from bench.errors import DataError
from bench.identify.base import Settings
from bench.identify.streaming import StreamingIdentifier
from bench.record import Record
from bench.score.level_uncertainty import level_probabilities
from bench.stream.stop import StopRule

__all__ = ["MaxClock", "RealClock", "clock_for", "record_samples", "csv_samples", "Watch",
           "watch", "format_line", "LEVEL_DRAWS", "GAP_RATIO"]

LEVEL_DRAWS = 200
"""Level draws per update: the Monte Carlo error of a Level probability ``p`` is
``sqrt(p (1 - p) / 200)``, at most 0.035 (0.015 at p = 0.95); the batch ``identify`` keeps its
4000 (:data:`bench.score.level_uncertainty.DRAWS`)."""
GAP_RATIO = 1.5


class MaxClock:
    """As fast as it goes: never waits (tests, studies)."""

    def wait_until(self, t_s: float) -> None:
        return None


class RealClock:
    """Record time ``t_s`` at wall time ``start + t_s / speed`` (``time.monotonic``)."""

    def __init__(self, speed: float = 1.0, sleep=time.sleep, now=time.monotonic):
        self.speed, self._sleep, self._now = float(speed), sleep, now
        self._start = None

    def wait_until(self, t_s: float) -> None:
        if self._start is None:
            self._start = self._now() - t_s / self.speed
        delay = self._start + t_s / self.speed - self._now()
        if delay > 0:
            self._sleep(delay)


def clock_for(speed) -> MaxClock | RealClock:
    """The clock of a ``--speed`` value: ``"max"`` or a positive number."""
    return MaxClock() if speed == "max" else RealClock(float(speed))


def record_samples(record: Record) -> Iterator[tuple[float, float, float]]:
    """``(t_s, u, y)`` of every sample of a one-output record."""
    for t, u, y in zip(record.time_s, record.inputs, record.outputs, strict=True):
        yield float(t), float(u), float(y)


def csv_samples(lines: Iterable[str], time_col: str, input_col: str, output_col: str,
                input_scale: float = 1.0, source: str = "stdin"
                ) -> Iterator[tuple[float, float, float]]:
    """``(t_s, u, y)`` of CSV lines (a header first); a field that is no number is NaN (a bad
    sample, reported by :class:`Watch`). :class:`DataError` for a header without the columns."""
    reader = csv.reader(line for line in lines if line.strip())
    header = next(reader, None)
    if header is None:
        raise DataError(f"{source}: no CSV header line")
    header = [h.strip() for h in header]
    for name, option in ((time_col, "--time"), (input_col, "--input"),
                         (output_col, "--output")):
        if name not in header:
            raise DataError(f"{source}: {option} {name!r}: no such column in the header "
                            f"({', '.join(header)})")
    idx = [header.index(c) for c in (time_col, input_col, output_col)]
    for row in reader:
        values = [_number(row[i]) if i < len(row) else math.nan for i in idx]
        yield values[0], input_scale * values[1], values[2]


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


@dataclass
class Update:
    """One update: the document ``watch --json`` writes (:meth:`to_dict`) and its timing."""

    t_s: float
    estimate: dict | None
    std_error: dict | None
    level: int | None
    level_probabilities: dict
    enough: bool
    reason: str
    compute_s: float = 0.0
    final: bool = False

    def to_dict(self) -> dict:
        return {"t_s": self.t_s, "estimate": self.estimate, "std_error": self.std_error,
                "level": self.level, "level_probabilities": self.level_probabilities,
                "enough": self.enough, "reason": self.reason}


class Watch:
    """The streaming loop (module docstring), fed one sample at a time.

    Parameters
    ----------
    settings : Settings
        czt-eem-oem's settings.
    dt : float
        Sample interval, s.
    hold : str
        How the input was applied.
    every_s : float
        Update interval, s of record time (rounded to whole samples).
    flight_condition : dict, optional
        As :func:`bench.score.fq.judge`; None: no Level.
    rule : StopRule, optional
    draws : int
        Level draws per update (:data:`LEVEL_DRAWS`).
    """

    def __init__(self, settings: Settings, dt: float, hold: str, every_s: float = 0.5,
                 flight_condition: dict | None = None, rule: StopRule | None = None,
                 draws: int = LEVEL_DRAWS):
        self.ident = StreamingIdentifier(settings, dt, hold)
        self.dt = float(dt)
        self.every_n = max(1, int(round(every_s / dt)))
        self.flight_condition, self.draws = flight_condition, int(draws)
        self.rule = rule or StopRule()
        self.enough_at: Update | None = None

    def push(self, u: float, y: float, t_s: float) -> Update | None:
        """Add a sample (at ``t_s``, the record's clock); the update if one is due."""
        self.ident.push(u, y)
        if self.ident.count % self.every_n == 0 and self.ident.count >= 2:
            return self.update(t_s)
        return None

    def update(self, t_s: float, final: bool = False) -> Update:
        """Re-fit, standard errors, Level and the stop rule now."""
        t0 = time.perf_counter()
        est = self.ident.update(final=final)
        if est is None:
            params = std = None
            why = self.ident.problem
        else:
            params, std = _finite_or_none(est.params), _finite_or_none(est.std_error)
            why = None if est.converged else f"the fit did not converge ({est.reason})"
        level, probs, p_level = self._level(est) if why is None else (None, {}, None)
        decision = self.rule.judge(None if why else params, std, level, p_level)
        out = Update(t_s, params, std, level, probs, decision.enough,
                     why or decision.reason, time.perf_counter() - t0, final)
        if out.enough and self.enough_at is None:
            self.enough_at = out
        return out

    def _level(self, est):
        if self.flight_condition is None:
            return None, {}, None
        try:
            lp = level_probabilities(est.theta, est.cov, self.flight_condition,
                                     draws=self.draws)
        except ValueError:
            return None, {}, None
        level = lp["at_estimate"]["overall"]
        return level, lp["probabilities"], lp["probabilities"]["overall"][str(level)]


def _finite_or_none(d: dict) -> dict:
    return {k: (v if math.isfinite(v) else None) for k, v in d.items()}


def watch(samples: Iterable[tuple[float, float, float]], settings: Settings, hold: str, *,
          dt: float | None = None, every_s: float = 0.5, clock=None,
          flight_condition: dict | None = None, rule: StopRule | None = None,
          draws: int = LEVEL_DRAWS, emit=None, report=None, source: str = "stdin",
          offset_s: float | None = None) -> tuple[list[Update], Watch | None, bool]:
    """Run the loop over ``samples`` (``(t_s, u, y)``); ``emit(update)`` for each update,
    ``report(line)`` for each bad sample. ``dt`` None: the first two samples' step.
    ``offset_s``: subtract the means of the first ``offset_s`` seconds (``--remove-offset
    initial`` on a stream: those samples are held back until then). Returns ``(updates, the
    loop, stopped_at_bad_sample)``."""
    clock = clock or MaxClock()
    emit = emit or (lambda update: None)
    checked = _Checked(samples, dt, report or (lambda line: None), source)
    updates: list[Update] = []
    loop, held, offsets, last_t = None, [], None if offset_s else (0.0, 0.0), None
    for t, u, y in checked:
        clock.wait_until(t)
        held.append((t, u, y))
        if offsets is None:
            if t - held[0][0] < offset_s - 1e-9:
                continue
            offsets = tuple(float(np.mean(col)) for col in np.array(held)[:, 1:].T)
        if loop is None:
            loop = Watch(settings, checked.step, hold, every_s, flight_condition, rule, draws)
        for th, uh, yh in held:
            update = loop.push(uh - offsets[0], yh - offsets[1], th)
            if update is not None:
                updates.append(update)
                emit(update)
        held, last_t = [], t
    if loop is not None and loop.ident.count >= 2:
        update = loop.update(last_t, final=True)
        updates.append(update)
        emit(update)
    return updates, loop, checked.stopped


class _Checked:
    """The samples with the bad ones reported (module docstring); the first sample is held
    until the second gives the interval (or ``dt`` is given)."""

    def __init__(self, samples, dt, report, source):
        self.samples, self.step, self.report, self.source = samples, dt, report, source
        self.stopped = False

    def __iter__(self):
        first, last_t = None, None
        for t, u, y in self.samples:
            if not (math.isfinite(t) and math.isfinite(u) and math.isfinite(y)):
                self._stop(f"sample at t = {t:.6g} s: a value is not a finite number")
                return
            if last_t is not None and t <= last_t:
                self.report(f"{self.source}: sample at t = {t:.6g} s: time at or before the "
                            f"previous sample's {last_t:.6g} s; dropped")
                continue
            if last_t is not None and self.step is None:
                self.step = t - last_t
            if last_t is not None and t - last_t > GAP_RATIO * self.step:
                self._stop(f"sample at t = {t:.6g} s: a gap of {t - last_t:.6g} s after "
                           f"{last_t:.6g} s (sample interval {self.step:.6g} s)")
                return
            last_t = t
            if self.step is None:
                first = (t, u, y)
                continue
            if first is not None:
                yield first
                first = None
            yield t, u, y

    def _stop(self, what):
        self.report(f"{self.source}: {what}; the stream stops here")
        self.stopped = True


_SHOWN = (("zeta", "zeta", ""), ("omega_rad_s", "omega", " rad/s"), ("tau_s", "tau", " s"))


def format_line(update: Update, rule: StopRule | None = None) -> str:
    """One text line of an update: time, estimate +- se, Level and its probability, the stop
    rule's verdict."""
    head = f"t {update.t_s:8.2f} s{' (end)' if update.final else ''}"
    if update.estimate is None:
        return f"{head}  no estimate: {update.reason}"
    parts = []
    for key, label, unit in _SHOWN:
        v, se = update.estimate.get(key), (update.std_error or {}).get(key)
        value = "nan" if v is None else f"{v:.4g}"
        err = "nan" if se is None else f"{se:.2g}"
        parts.append(f"{label} {value} +- {err}{unit}")
    if update.level is not None:
        p = update.level_probabilities["overall"][str(update.level)]
        parts.append(f"Level {update.level} (p {p:.2f})")
    verdict = "ENOUGH" if update.enough else "not yet"
    return f"{head}  {'  '.join(parts)}  {verdict}: {update.reason}"


def write_stream(updates_out, json_out, text_out=sys.stdout):
    """An ``emit`` for :func:`watch`: JSON lines to ``json_out`` (a file object) or text lines
    to ``text_out``."""
    import json

    from bench.jsonio import clean

    def emit(update: Update) -> None:
        if json_out is not None:  # one document a line (JSON lines)
            json_out.write(json.dumps(clean(update.to_dict())) + "\n")
            json_out.flush()
        else:
            text_out.write(format_line(update) + "\n")
            text_out.flush()
        updates_out.append(update)
    return emit
