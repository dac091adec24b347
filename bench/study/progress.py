"""Progress of a command by phase, with a time estimate, and its wall time split by phase.

A phase (truth, runs, report) is a count of equal-ish steps: after each step the phase's
elapsed time and an estimate of what is left (elapsed / done x left: the steps so far as the
rate) go to stderr when it is a terminal, at most once a second and always at the phase's end.
The run phase is split into simulation and identification by the workers' own times (each
row's ``seconds`` and ``extra.simulate_seconds``): the phase's wall time shared in proportion,
because workers interleave both. ``done in`` is the wall time since the clock started (the
command's start), and the phases add up to it (``other``: what lies between them, such as
opening the store).
"""

from __future__ import annotations

import sys
import time

__all__ = ["PhaseClock", "split_runs"]


class PhaseClock:
    """Wall time of one command by phase, with progress lines on ``stream``.

    Examples
    --------
    >>> import io
    >>> clock = PhaseClock(stream=io.StringIO(), show=True)
    >>> with clock.phase("truth", total=2) as step:
    ...     step(); step()
    >>> sorted(clock.seconds)
    ['truth']
    """

    def __init__(self, stream=None, clock=time.perf_counter, every_s: float = 1.0,
                 started: float | None = None, show: bool | None = None):
        self.stream = sys.stderr if stream is None else stream
        # progress lines only on a terminal, as tqdm's bar (``disable=None``): a log or a
        # caller reading stderr keeps its one line per error; done_line is the caller's to print
        self.show = _isatty(self.stream) if show is None else show
        self._clock = clock
        self.started = clock() if started is None else started  # on ``clock``'s scale
        self.seconds: dict[str, float] = {}
        self.every_s = every_s

    def phase(self, name: str, total: int | None = None, unit: str = "step"):
        """A context manager for phase ``name`` of ``total`` steps; yields ``step(n=1)``."""
        return _Phase(self, name, total, unit)

    def add(self, name: str, seconds: float) -> None:
        self.seconds[name] = self.seconds.get(name, 0.0) + float(seconds)

    def wall(self) -> float:
        return self._clock() - self.started

    def done_line(self) -> str:
        """``done in W s (truth a s, ...)``: the wall time, then each phase, ``other`` last."""
        wall = self.wall()
        parts = dict(self.seconds)
        other = wall - sum(parts.values())
        if other >= 0.05:
            parts["other"] = other
        return f"done in {wall:.1f} s ({', '.join(f'{k} {v:.1f} s' for k, v in parts.items())})"

    def _print(self, text: str) -> None:
        if self.show:
            print(text, file=self.stream, flush=True)


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class _Phase:
    def __init__(self, clock: PhaseClock, name, total, unit):
        self.clock, self.name, self.total, self.unit = clock, name, total, unit
        self.done = 0

    def __enter__(self):
        self.t0 = self.clock._clock()
        self.last = self.t0
        if self.total:
            self.clock._print(f"{self.name}: 0/{self.total} {self.unit}s")
        return self.step

    def step(self, n: int = 1) -> None:
        self.done += n
        now = self.clock._clock()
        if now - self.last < self.clock.every_s and self.done != self.total:
            return
        self.last = now
        elapsed = now - self.t0
        line = f"{self.name}: {self.done}/{self.total or '?'} {self.unit}s, {elapsed:.1f} s"
        if self.total and 0 < self.done < self.total:
            line += f", about {elapsed / self.done * (self.total - self.done):.0f} s left"
        self.clock._print(line)

    def __exit__(self, *exc):
        self.clock.add(self.name, self.clock._clock() - self.t0)
        return False


def split_runs(rows, wall_s: float) -> dict[str, float]:
    """The run phase's wall time ``wall_s`` shared between ``simulation`` and ``identification``
    in proportion to the rows' own simulation and identification seconds (module docstring)."""
    sim = sum(float((r.get("extra") or {}).get("simulate_seconds") or 0.0) for r in rows)
    ident = sum(float(r.get("seconds") or 0.0) for r in rows)
    if sim + ident <= 0:
        return {"simulation": 0.0, "identification": wall_s}
    return {"simulation": wall_s * sim / (sim + ident),
            "identification": wall_s * ident / (sim + ident)}
