"""Channels with their own time stamps onto one uniform grid.

Rules, in order:

- every channel's time stamps must be finite and increase strictly;
- channels that share one time vector (a CSV file's time column) are used sample for sample if it
  is uniform (every step within 0.1 % of the median step); a non-uniform shared time vector is
  an error unless a rate is given;
- otherwise (channels with time stamps of their own, or a given rate) the grid runs over the
  time all channels cover, at the given rate or else the lowest rate (1 / median step) of the
  input and output channels, on the samples of a channel recorded uniformly at that rate where
  there is one. A channel already on the grid is used as recorded; a faster
  channel is low-pass filtered before it is sampled (zero-phase Butterworth: order 8, applied
  forward and backward, cut-off 0.8 x the grid's Nyquist frequency, on the channel's own
  uniform grid, so no delay is added), then linearly interpolated; a slower or irregular one is
  linearly interpolated;
- a channel held between its samples (the input of ``--hold zoh``: a logged setpoint stream is
  what a controller holds until the next message) is sampled as held at every rate: each grid
  instant takes the channel's latest sample at or before it, never a filtered or interpolated
  value (a ramp between held samples would shift its steps by half a sample of its own rate);
  on a grid whose instants include the channel's own this is its zero-order hold exactly;
- inside the span used, a step longer than :data:`MAX_STEP_RATIO` times a channel's median step
  is a gap: an error naming the channel and the time span, never interpolated over.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.errors import DataError
from bench.records.channel import Channel

__all__ = ["Grid", "resample", "MAX_STEP_RATIO", "UNIFORM_TOLERANCE", "ANTI_ALIAS_ORDER",
           "ANTI_ALIAS_CUTOFF"]

MAX_STEP_RATIO = 3.0       # a step above this multiple of the median step is a gap
UNIFORM_TOLERANCE = 1e-3   # steps within this fraction of the median step are uniform
ANTI_ALIAS_ORDER = 8       # Butterworth order of the low-pass before decimation
ANTI_ALIAS_CUTOFF = 0.8    # its cut-off as a fraction of the grid's Nyquist frequency


@dataclass(frozen=True)
class Grid:
    """Channels on one uniform grid: ``time_s`` in the file's clock, ``values`` by role,
    the ``rate_hz`` and why (``rate_rule``), what was done to each channel (``notes``)."""

    time_s: np.ndarray
    values: dict[str, np.ndarray]
    rate_hz: float
    rate_rule: str
    notes: dict[str, str]
    channel_rates_hz: dict[str, float]


def _check_time(ch: Channel, path: Path, word: str, role: str) -> None:
    t = ch.time_s
    label = f"{path}: {word} {ch.time_name or ch.name!r}"
    if t.size < 2:
        raise DataError(f"{label}: {t.size} time stamp(s); a record needs many")
    if not np.all(np.isfinite(t)):
        raise DataError(f"{label}: NaN or inf time stamps")
    if t.shape != ch.values.shape:
        raise DataError(f"{path}: --{role} {ch.name!r}: {ch.values.size} samples but "
                        f"{t.size} time stamps in {ch.time_name!r}")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        i = int(back[0]) + 1
        raise DataError(f"{label}: time must increase strictly (for --{role} {ch.name!r}: "
                        f"sample {i} at t = {t[i]:.6g} s follows t = {t[i - 1]:.6g} s)")


def _finite_span(ch: Channel, path: Path, role: str, start: float, end: float
                 ) -> tuple[int, int]:
    """Indices ``lo, hi`` of the samples of ``ch`` to keep: its finite run around the span used
    ``[start, end]`` (a step's slack), so that no filter or interpolation reaches a NaN or inf
    outside it; NaN or inf inside the span is an error naming the channel and the time."""
    t, x = ch.time_s, ch.values
    bad = ~np.isfinite(x)
    if not bad.any():
        return 0, t.size
    slack = _median_step(t)
    inside = bad & (t >= start - slack) & (t <= end + slack)
    if inside.any():
        i = int(np.flatnonzero(inside)[0])
        raise DataError(f"{path}: --{role} {ch.name!r}: NaN or inf at t = {t[i]:.6g} s; "
                        "every sample of the span used must be finite (cut it out with "
                        "--window)")
    before = np.flatnonzero(bad & (t < start))
    after = np.flatnonzero(bad & (t > end))
    return (int(before[-1]) + 1 if before.size else 0), (int(after[0]) if after.size else t.size)


def _finite_channels(channels: dict[str, Channel], path: Path, start: float, end: float
                     ) -> dict[str, Channel]:
    """The channels cut to their finite runs (:func:`_finite_span`); channels on one clock are
    cut alike, so they stay on it."""
    spans = {role: _finite_span(ch, path, role, start, end) for role, ch in channels.items()}
    clocks = list(channels.values())
    if all(np.array_equal(c.time_s, clocks[0].time_s) for c in clocks):
        lo, hi = max(s[0] for s in spans.values()), min(s[1] for s in spans.values())
        spans = dict.fromkeys(channels, (lo, hi))
    return {role: ch if spans[role] == (0, ch.time_s.size) else
            dataclasses.replace(ch, time_s=ch.time_s[slice(*spans[role])],
                                values=ch.values[slice(*spans[role])])
            for role, ch in channels.items()}


def _median_step(t: np.ndarray) -> float:
    return float(np.median(np.diff(t)))


def _check_gaps(ch: Channel, path: Path, word: str, start: float, end: float,
                max_step_ratio: float) -> None:
    t = ch.time_s
    steps = np.diff(t)
    med = _median_step(t)
    inside = (t[1:] > start) & (t[:-1] < end)
    long = np.flatnonzero(inside & (steps > max_step_ratio * med))
    if long.size:
        i = int(long[0])
        raise DataError(f"{path}: {word} {ch.name!r}: a gap of {steps[i]:.6g} s from "
                        f"t = {t[i]:.6g} s to {t[i + 1]:.6g} s (more than {max_step_ratio:g} x "
                        f"its median step {med:.6g} s); cut it out with a window")


def _is_on(t: np.ndarray, start: float, rate_hz: float) -> bool:
    """True if the stamps ``t`` sit on the grid ``start + k / rate_hz`` (within tolerance)."""
    k = np.round((t - start) * rate_hz)
    return bool(np.max(np.abs(t - (start + k / rate_hz))) <= UNIFORM_TOLERANCE / rate_hz
                and np.all(np.diff(k) == 1))


def _shared_clock(channels: dict[str, Channel], path: Path, word: str,
                  window, max_step_ratio: float = MAX_STEP_RATIO) -> Grid:
    first = next(iter(channels.values()))
    t = first.time_s
    start, end = window if window is not None else (t[0], t[-1])
    # a gap is a gap, said so (named by the shared time stamps), before any non-uniformity
    _check_gaps(dataclasses.replace(first, name=first.time_name or first.name), path, word,
                start, end, max_step_ratio)
    steps = np.diff(t)
    dt = float(np.median(steps))
    used = (t[1:] > start) & (t[:-1] < end)  # the steps inside the span used
    steps, t_used = steps[used], t[:-1][used]
    if steps.size and np.max(np.abs(steps - dt)) > UNIFORM_TOLERANCE * dt:
        worst = int(np.argmax(np.abs(steps - dt)))
        raise DataError(f"{path}: {word} {first.time_name!r}: non-uniform sampling (step "
                        f"{steps[worst]:.6g} s after t = {t_used[worst]:.6g} s, median "
                        f"{dt:.6g} s); "
                        "resample to a uniform grid first, or give a rate (--rate) to resample")
    keep = slice(None)
    if window is not None:
        tol = UNIFORM_TOLERANCE * dt
        idx = np.flatnonzero((t >= window[0] - tol) & (t <= window[1] + tol))
        if idx.size < 2:
            raise DataError(f"{path}: window [{window[0]:g}, {window[1]:g}] s holds "
                            f"{idx.size} sample(s) of {word} {first.time_name!r}")
        keep = slice(int(idx[0]), int(idx[-1]) + 1)
    rate = 1.0 / dt
    return Grid(t[keep], {role: ch.values[keep] for role, ch in channels.items()}, rate,
                "the channels' own rate", {role: "as recorded" for role in channels},
                {role: rate for role in channels})


def _anti_alias(ch: Channel, rate_hz: float, own_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """The channel on its own uniform grid, low-pass filtered for sampling at ``rate_hz``."""
    import scipy.signal

    t, x = ch.time_s, ch.values
    if not _is_on(t, t[0], own_hz):
        t_u = t[0] + np.arange(int(np.floor((t[-1] - t[0]) * own_hz + 1e-9)) + 1) / own_hz
        x = np.interp(t_u, t, x)
        t = t_u
    sos = scipy.signal.butter(ANTI_ALIAS_ORDER, ANTI_ALIAS_CUTOFF * rate_hz / 2.0, fs=own_hz,
                              output="sos")
    return t, scipy.signal.sosfiltfilt(sos, x)


def _aligned_start(channels: dict[str, Channel], start: float, rate_hz: float) -> float:
    """The first stamp at or after ``start`` of a channel whose own samples lie on a grid at
    ``rate_hz`` (it is then used as recorded), else ``start``."""
    tol = UNIFORM_TOLERANCE / rate_hz
    for ch in channels.values():
        t = ch.time_s
        if _is_on(t, t[0], rate_hz):
            return float(t[np.searchsorted(t, start - tol)])
    return start


def _sample(ch: Channel, grid_t: np.ndarray, rate_hz: float,
            held: bool = False) -> tuple[np.ndarray, str]:
    t = ch.time_s
    own_hz = 1.0 / _median_step(t)
    i0 = int(np.searchsorted(t, grid_t[0] - UNIFORM_TOLERANCE / rate_hz))
    part = t[i0:i0 + grid_t.size]
    if part.size == grid_t.size and np.max(np.abs(part - grid_t)) <= UNIFORM_TOLERANCE / rate_hz:
        return ch.values[i0:i0 + grid_t.size], "as recorded"
    if held:
        # the latest sample at or before each instant (stamps within tolerance count as at it)
        idx = np.searchsorted(t, grid_t + UNIFORM_TOLERANCE / rate_hz, side="right") - 1
        return ch.values[np.clip(idx, 0, t.size - 1)], (
            f"held (zero-order hold) from {own_hz:.6g} Hz: the latest sample at or before each "
            "instant")
    if own_hz > rate_hz * (1.0 + UNIFORM_TOLERANCE):
        t_f, x_f = _anti_alias(ch, rate_hz, own_hz)
        return np.interp(grid_t, t_f, x_f), (
            f"zero-phase Butterworth low-pass (order {ANTI_ALIAS_ORDER}, forward and backward) "
            f"at {ANTI_ALIAS_CUTOFF * rate_hz / 2:.4g} Hz ({ANTI_ALIAS_CUTOFF:g} x the grid's "
            f"Nyquist frequency), then linear interpolation from {own_hz:.6g} Hz")
    return np.interp(grid_t, t, ch.values), f"linear interpolation from {own_hz:.6g} Hz"


def resample(channels: dict[str, Channel], path: Path, word: str, *, rate_hz: float | None = None,
             window: tuple[float, float] | None = None, rate_roles=("input", "output"),
             max_step_ratio: float = MAX_STEP_RATIO, held=()) -> Grid:
    """Put ``channels`` (role -> Channel) on one uniform grid by the module's rules.

    ``window`` ``(T0, T1)`` (the file's clock, s) limits the grid and the gap check to that span;
    it must lie inside the time all channels cover. ``rate_roles``: the channels whose lowest rate
    sets the grid's when ``rate_hz`` is not given; ``held``: the roles of channels held between
    their samples (sampled as held, module rules). Raises :class:`DataError` naming the file and
    the channel.
    """
    for role, ch in channels.items():
        _check_time(ch, path, word, role)
    start = max(float(ch.time_s[0]) for ch in channels.values())
    end = min(float(ch.time_s[-1]) for ch in channels.values())
    spans = ", ".join(f"{role} {ch.time_s[0]:.6g}..{ch.time_s[-1]:.6g} s"
                      for role, ch in channels.items())
    if start >= end:
        raise DataError(f"{path}: the channels do not overlap in time ({spans})")
    if window is not None:
        t0, t1 = (float(v) for v in window)
        slack = 0.5 * min(_median_step(ch.time_s) for ch in channels.values())
        if not t0 < t1:
            raise DataError(f"{path}: window [{t0:g}, {t1:g}] s: T0 must be below T1")
        if t0 < start - slack or t1 > end + slack:
            raise DataError(f"{path}: window [{t0:g}, {t1:g}] s is outside the record: the "
                            f"channels cover {start:.6g}..{end:.6g} s ({spans})")
        start, end = max(t0, start), min(t1, end)
    channels = _finite_channels(channels, path, start, end)
    clocks = list(channels.values())
    if rate_hz is None and all(np.array_equal(c.time_s, clocks[0].time_s) for c in clocks):
        return _shared_clock(channels, path, word, window and (start, end), max_step_ratio)
    for ch in channels.values():
        _check_gaps(ch, path, word, start, end, max_step_ratio)
    own = {role: 1.0 / _median_step(ch.time_s) for role, ch in channels.items()}
    if rate_hz is None:
        rate_hz = min(own[r] for r in rate_roles if r in own)
        rule = "the lowest rate of the input and output channels"
    else:
        if not rate_hz > 0:
            raise DataError(f"{path}: rate {rate_hz!r} Hz: must be positive")
        rule = "given"
    first = _aligned_start(channels, start, rate_hz)
    grid_t = first + np.arange(max(0, int(np.floor((end - first) * rate_hz + 1e-6)) + 1)) / rate_hz
    if grid_t.size < 2:
        raise DataError(f"{path}: {start:.6g}..{end:.6g} s holds {grid_t.size} sample(s) at "
                        f"{rate_hz:.6g} Hz")
    values, notes = {}, {}
    for role, ch in channels.items():
        values[role], notes[role] = _sample(ch, grid_t, rate_hz, role in held)
    return Grid(grid_t, values, float(rate_hz), rule, notes, own)
