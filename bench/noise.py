"""Measurement noise and sensor models. Every random draw comes from ``numpy.random.default_rng``.

Noise definition (how the bench reads Table 2's "x% noise"): white Gaussian noise added to the
measured output with standard deviation ``level * RMS(clean output over the whole record)``;
optionally likewise on the measured input (``input_level``).

The generator of run ``k`` is seeded from ``(seed, record_key, k)`` where ``record_key`` is a
hash of every case parameter that shapes the record (all but ``identify.*``), so the methods of
a method comparison see the very same noisy records (common random numbers).

Sensors (:class:`Sensor`, :func:`measure`, :func:`measure_record`; scenario tables ``[noise]``
and ``[noise.input]``) add to that noise what a flight-test instrumentation chain does to a
channel, in the order the chain does it: an analogue anti-alias filter on the continuous signal,
the channel's sampling instant skewed against the record's time stamps, noise and bias on the
sample, then the converter's quantisation. What each does to the identifiers:

- **noise** ``level`` / ``std``: scatter; ``czt-eem-oem``'s standard errors assume it white in
  time, so ``gauss-markov`` noise (power concentrated below ``1/correlation_s``, inside the
  band) makes its error bars too small. Noise on the input channel is an errors-in-variables
  problem: the estimates are biased (the gain toward zero where the input's noise is large
  against its excitation), not only scattered.
- **bias**: a record that is not at rest at its ends; it breaks ``czt-eem-oem``'s at-rest
  assumption (``end_terms = "auto"`` may switch the end terms on) and puts a ``1/(j omega)``
  leak into the lowest frequencies of both identifiers (low-frequency gain, ``1/T_theta2``).
- **quantum**: for a signal spanning many steps about white noise of variance ``quantum^2/12``
  (Widrow & Kollar, *Quantization Noise*, Cambridge, 2008); a small input moving across few steps
  gives a deterministic, signal-correlated error instead, which biases rather than scatters.
- **skew_s**: the output delayed against the input adds ``skew_s`` to the identified ``tau``
  (an input delayed subtracts it, and a delay cannot go below 0: ``tau_on_bound``).
- **anti_alias_hz**: a Butterworth filter's phase lag, at low frequency a delay of
  ``1 / (omega_c sin(pi / (2 order)))`` (the ``s`` coefficient of the normalised Butterworth
  polynomial), goes into ``tau``; the same filter on both channels cancels in ``Y/U``, once the
  record says the filtered stick is no longer held (``hold = "none"``: otherwise the hold's half
  sample is taken off ``tau``).
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np
import scipy.signal

from bench.checks import Param, check_table

__all__ = ["run_rng", "add_noise", "key_to_int", "Sensor", "SENSOR_KINDS", "SENSOR_PARAMS",
           "measure", "measure_record", "gauss_markov", "skew", "quantise", "anti_alias",
           "sensor_problems", "sensor_from_table", "split_samples", "noise_std"]

SENSOR_KINDS = ("white", "gauss-markov")
MAX_LEVEL = 1.0  # the largest [noise] level: noise RMS equal to the clean RMS
# the keys of [noise] and [noise.input] (the interface names first), their defaults and rules
SENSOR_PARAMS = {p.name: p for p in (
    Param("kind", str, "white", "white or first-order Gauss-Markov noise", choices=SENSOR_KINDS),
    Param("correlation_s", float, 0.5, "correlation time of gauss-markov noise", lo=0,
          lo_open=True, unit="s"),
    # a fraction, not a percentage: at most 1 (noise std as large as the clean signal's RMS,
    # 0 dB; the studies go to 0.3); larger noise in physical units is `std`
    Param("level", float, 0.0, "noise std as a fraction of the clean channel's RMS (0.1 is "
          "10 %)", lo=0, hi=MAX_LEVEL),
    Param("std", float, 0.0, "noise std in the channel's units (variances add to level's)",
          lo=0),
    Param("bias", float, 0.0, "constant offset in the channel's units"),
    Param("quantum", float, 0.0, "quantisation step in the channel's units (0: none)", lo=0),
    Param("skew_s", float, 0.0, "delay of the channel's sampling instant (negative: advance)",
          unit="s"),
    Param("anti_alias_hz", float, None, "cut-off of an analogue Butterworth anti-alias filter",
          lo=0, lo_open=True, unit="Hz"),
    Param("anti_alias_order", int, 2, "order of the anti-alias filter", lo=1, hi=8),
)}


def key_to_int(key: str) -> int:
    """A stable 32-bit integer of a text key (CRC-32; independent of Python's hash seed)."""
    return zlib.crc32(key.encode())


def run_rng(seed: int, record_key: str, run_index: int) -> np.random.Generator:
    """The generator of run ``run_index`` of the record ``record_key``."""
    return np.random.default_rng(np.random.SeedSequence([seed, key_to_int(record_key),
                                                         run_index]))


def _rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def noise_std(level: float, std: float, clean) -> float:
    """A channel's noise std: ``level`` x the RMS of its clean signal and the absolute ``std``,
    their variances added (the ``[noise]`` keys ``level`` and ``std``)."""
    return math.hypot(float(level) * _rms(clean), float(std))


def add_noise(rng: np.random.Generator, inputs, outputs, level: float, input_level: float = 0.0):
    """Measured (inputs, outputs): clean signals plus white Gaussian noise as defined above."""
    y = outputs + rng.standard_normal(len(outputs)) * (level * _rms(outputs))
    u = inputs + rng.standard_normal(len(inputs)) * (input_level * _rms(inputs))
    return u, y


@dataclass(frozen=True)
class Sensor:
    """What one measured channel adds to its clean signal (module docstring).

    Parameters
    ----------
    kind : {"white", "gauss-markov"}
        White noise, or first-order Gauss-Markov noise of correlation time ``correlation_s``.
    correlation_s : float
        Correlation time of ``gauss-markov`` noise (s), > 0; unused for ``white``.
    level : float
        Noise std as a fraction of the clean channel's RMS over the record.
    std : float
        Noise std in the channel's units; independent of ``level``'s part (the variances add).
    bias : float
        Constant offset in the channel's units.
    quantum : float
        Quantisation step in the channel's units (0: none); samples are rounded to the nearest
        multiple, halves to even (``numpy.round``).
    skew_s : float
        Delay of the channel's sampling instant against the record's time stamps (s); negative
        is an advance.
    anti_alias_hz : float or None
        Cut-off of an analogue Butterworth anti-alias filter (Hz), None for none.
    anti_alias_order : int
        Order of that filter.
    """

    kind: str = SENSOR_PARAMS["kind"].default
    correlation_s: float = SENSOR_PARAMS["correlation_s"].default
    level: float = SENSOR_PARAMS["level"].default
    std: float = SENSOR_PARAMS["std"].default
    bias: float = SENSOR_PARAMS["bias"].default
    quantum: float = SENSOR_PARAMS["quantum"].default
    skew_s: float = SENSOR_PARAMS["skew_s"].default
    anti_alias_hz: float | None = SENSOR_PARAMS["anti_alias_hz"].default
    anti_alias_order: int = SENSOR_PARAMS["anti_alias_order"].default

    def __post_init__(self):
        values = {k: getattr(self, k) for k in SENSOR_PARAMS if getattr(self, k) is not None}
        problems = check_table("Sensor", "", values, SENSOR_PARAMS)
        if problems:
            raise ValueError("; ".join(problems))


def gauss_markov(rng: np.random.Generator, n: int, dt: float, correlation_s: float) -> np.ndarray:
    """``n`` samples of unit-variance first-order Gauss-Markov noise, started in steady state.

    The exact discrete form of ``dx/dt = -x / T + w`` sampled every ``dt``: the AR(1) recursion
    ``x[k] = phi x[k-1] + sqrt(1 - phi^2) e[k]``, ``phi = exp(-dt / T)``, ``x[0] = e[0]``, with
    ``e`` the generator's next ``n`` standard normal draws; its autocorrelation is
    ``exp(-|k| dt / T)`` at every lag (Gelb, *Applied Optimal Estimation*, 1974, ch. 3).
    """
    e = rng.standard_normal(n)
    phi = math.exp(-dt / correlation_s)
    drive = e * math.sqrt(1.0 - phi * phi)
    drive[:1] = e[:1]
    return scipy.signal.lfilter([1.0], [1.0, -phi], drive)


def split_samples(delay_s: float, dt: float) -> tuple[int, float]:
    """``delay_s`` as ``(m, f)``: ``m`` whole samples (floor, so negative for an advance) and the
    fraction ``f`` of a sample in ``[0, 1)``; a fraction within 1e-9 of 0 or 1 is rounding
    error of a whole number of samples."""
    shift = delay_s / dt
    whole = math.floor(shift)
    frac = shift - whole
    if frac > 1.0 - 1e-9:
        return whole + 1, 0.0
    return whole, (0.0 if frac < 1e-9 else frac)


def skew(x: np.ndarray, dt: float, skew_s: float) -> np.ndarray:
    """The channel ``x`` sampled ``skew_s`` seconds late: ``x(t_k - skew_s)``.

    A whole number of samples is an exact shift; a fractional remainder is linear interpolation
    between the two neighbouring samples (for ``skew_s = (m + f) dt``, a filter of response
    ``e^(-j omega m dt) (1 - f + f e^(-j omega dt))``: a delay of ``f dt`` at low frequency, a
    gain droop of ``f (1 - f) (1 - cos(omega dt))`` to first order). Before the first sample the
    channel holds its first value, after the last its last (a record that starts and ends at
    trim).
    """
    x = np.asarray(x, dtype=float)
    whole, frac = split_samples(skew_s, dt)
    idx = np.arange(len(x)) - whole
    late = x[np.clip(idx, 0, len(x) - 1)]
    if frac == 0.0:
        return late
    early = x[np.clip(idx - 1, 0, len(x) - 1)]
    return (1.0 - frac) * late + frac * early


def quantise(x: np.ndarray, quantum: float) -> np.ndarray:
    """``x`` rounded to the nearest multiple of ``quantum`` (halves to even)."""
    return quantum * np.round(np.asarray(x, dtype=float) / quantum)


def anti_alias(x: np.ndarray, dt: float, cutoff_hz: float, order: int = 2,
               hold: str = "none") -> np.ndarray:
    """Samples of ``x`` after an analogue Butterworth low-pass of ``order`` at ``cutoff_hz``.

    The filter acts on the continuous signal before sampling; on sampled data it is realised
    exactly for the continuous signal the samples stand for: a held signal (``hold = "zoh"``, the
    simulated stick) with the zero-order-hold discretisation, a sampled continuous signal
    (``"none"``) taken as linear between samples with the first-order-hold (triangle)
    discretisation (Franklin, Powell & Workman, *Digital Control of Dynamic Systems*, 3rd ed.,
    1998, ch. 6). The filter starts in steady state at the first sample (unity DC gain), so a
    record at rest stays at rest.
    """
    b, a = scipy.signal.butter(order, 2.0 * math.pi * cutoff_hz, analog=True)
    method = "zoh" if hold == "zoh" else "foh"
    num, den, _ = scipy.signal.cont2discrete((b, a), dt, method=method)
    num = np.atleast_1d(np.squeeze(num))
    x = np.asarray(x, dtype=float)
    zi = scipy.signal.lfilter_zi(num, den) * x[0]
    return scipy.signal.lfilter(num, den, x, zi=zi)[0]


def _draw(rng, sensor: Sensor, n: int, dt: float) -> np.ndarray:
    if sensor.kind == "gauss-markov":
        return gauss_markov(rng, n, dt, sensor.correlation_s)
    return rng.standard_normal(n)


def measure(rng: np.random.Generator, clean: np.ndarray, dt: float, sensor: Sensor,
            hold: str = "none") -> np.ndarray:
    """The channel ``clean`` as ``sensor`` records it (module docstring for the order).

    Draws exactly ``len(clean)`` standard normal numbers from ``rng`` whatever the sensor, so
    every sensor setting of a run shares the same unit draws (common random numbers). The noise
    std is ``hypot(level * RMS(clean), std)``; with only ``level`` set the result equals
    ``clean + draws * (level * RMS(clean))`` bit for bit (:func:`add_noise`'s arithmetic).
    ``hold`` is the channel's sample convention, for the anti-alias filter.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> measure(rng, np.zeros(4), 0.1, Sensor(bias=0.5, quantum=0.25)).tolist()
    [0.5, 0.5, 0.5, 0.5]
    """
    clean = np.asarray(clean, dtype=float)
    unit = _draw(rng, sensor, len(clean), dt)
    x = clean
    if sensor.anti_alias_hz is not None:
        x = anti_alias(x, dt, sensor.anti_alias_hz, sensor.anti_alias_order, hold)
    if sensor.skew_s != 0.0:
        x = skew(x, dt, sensor.skew_s)
    x = x + unit * noise_std(sensor.level, sensor.std, clean)
    if sensor.bias != 0.0:
        x = x + sensor.bias
    if sensor.quantum > 0.0:
        x = quantise(x, sensor.quantum)
    return x


def measure_record(rng: np.random.Generator, inputs: np.ndarray, outputs: np.ndarray, dt: float,
                   output_sensor: Sensor, input_sensor: Sensor | None = None,
                   hold: str = "zoh") -> tuple[np.ndarray, np.ndarray]:
    """Measured (inputs, outputs) of a clean record, the output's draws first.

    The draw order is :func:`add_noise`'s, so with ``Sensor(level=level)`` and
    ``Sensor(level=input_level)`` (or ``input_sensor=None`` for ``input_level = 0``) the result
    equals ``add_noise(rng, inputs, outputs, level, input_level)`` bit for bit. ``hold`` is the
    input channel's sample convention (the output is a sampled continuous signal).
    """
    y = measure(rng, outputs, dt, output_sensor, hold="none")
    u = measure(rng, inputs, dt, input_sensor or Sensor(), hold=hold)
    return u, y


def sensor_problems(table: dict, where: str, field: str = "noise", ignore=()) -> list[str]:
    """Every problem of a sensor table (``[noise]``, ``[noise.input]``), one line each.

    ``field`` names the table in the messages; keys in ``ignore`` (the nested ``input`` table, a
    legacy key) are left to the caller.
    """
    if not isinstance(table, dict):
        return [f"{where}: {field}: must be a table, got {table!r}"]
    return check_table(where, field, table, SENSOR_PARAMS, known={*SENSOR_PARAMS, *ignore})


def sensor_from_table(table: dict, ignore=()) -> Sensor:
    """A :class:`Sensor` from a table :func:`sensor_problems` accepted (defaults for the rest)."""
    return Sensor(**{k: SENSOR_PARAMS[k].coerce(v) for k, v in table.items() if k not in ignore})
