"""A pilot in the loop: pitch-attitude tracking of crossover-model form (``[pilot]`` table).

The pilot holds attitude (command 0) against gusts while an automated excitation is added to the
stick, as in flight-test practice (Tischler & Remple, *Aircraft and Rotorcraft System
Identification*, 2nd ed., 2012, ch. 5):

    stick = Y_p(s) (0 - theta) + remnant + excitation,
    Y_p(s) = gain e^(-delay_s s) (lead_s s + 1) / (lag_s s + 1),

the quasi-linear pilot of McRuer & Jex ("A review of quasi-linear pilot models", IEEE Trans.
HFE-8(3), 1967) in the lead-lag form with a fixed delay of Neal & Smith (AFFDL-TR-70-74, 1970).
McRuer's crossover model says the pilot adapts ``Y_p`` so that ``Y_p Y_c ~ omega_c e^(-tau_e s)
/ s`` near the crossover ``omega_c``. Defaults, with their sources:

- ``delay_s = 0.25``: between the 0.3 s of Neal & Smith and the 0.2 s of the revised Neal-Smith
  criterion (Mooij, AGARD LS-157, 1988); a whole 8 samples at 32 samples/s.
- ``lead_s = 1.0``, ``lag_s = 0.1``: above the short period ``theta/F_es`` behaves as ``K/s^2``,
  for which the crossover model has the pilot generate lead below crossover (McRuer & Jex);
  ``1/lead_s`` at about ``omega_sp`` of the seed paper's F-14 (1.05 rad/s), ``lag_s`` about the
  0.1 s neuromuscular lag ``T_N`` of McRuer's precision model.
- ``gain``: by default (None) chosen so that ``|Y_p(j w_c) theta/F_es(j w_c)| = 1`` at
  ``crossover_rad_s = 2.0`` on the plant's own frequency response (:func:`crossover_gain`),
  so the gain follows the plant's units; 2 rad/s is of the order of the closed-loop bandwidths
  the Neal-Smith family of pitch-tracking criteria asks for (3.5 rad/s in Neal & Smith; 3.0 and,
  for transports, 1.2 rad/s in Mooij 1988).
- ``remnant = 0.2``: the part of the stick not linearly related to the attitude, as a std
  relative to the RMS of the pilot's linear stick output; relative because remnant scales with
  the variances of the displayed signals (Levison, Baron & Kleinman, "A model for human
  controller remnant", IEEE Trans. MMS-10(4), 1969). The 0.2 itself is the bench's choice.
  It is white noise through ``1 / (s / remnant_bandwidth_rad_s + 1)``, the neuromotor lag of
  about 0.1 s (``remnant_bandwidth_rad_s = 10``; Kleinman, Baron & Levison, "An optimal control
  model of human response", Automatica 6, 1970).

Realisation (one for every plant kind, :meth:`Pilot.discrete`): the pilot acts at the record's
sample rate. It perceives attitude ``delay_s`` late, ``delay_s = m dt + f dt``: ``m`` whole
samples exact, the fraction by linear interpolation between two attitude samples; its lead-lag
is discretised with a first-order hold (exact for a perceived attitude linear between samples);
its stick is held between samples, which adds half a sample to its effective delay against the
continuous ``Y_p``. :class:`DiscretePilot` steps it one sample at a time inside a plant's own
simulation loop (JSBSim, FMU).

Simulated plants (:func:`flown_by`: ``jsbsim``, ``fmu``): the plant's own loop steps a
:class:`DiscretePilot` at the record's rate (``plant.fly``), the pilot perceiving the recorded
attitude (JSBSim ``attitude/theta-rad``; an FMU's ``theta`` output, else its pitch rate
integrated by the trapezoid rule) as a perturbation from trim. In turbulence the pilot flies the
warm-up too (no excitation, no remnant there). The remnant's scale is the RMS of the pilot's
stick in the same run flown without remnant (the first pass), as for linear plants, so a run
costs two simulations; its draws come from the generator handed in (the harness's second child
of the run's ``SeedSequence``), so a run is the same bit for bit wherever it runs.

Linear plants (:func:`closed_loop`): python-control interconnects the rational parts (the
plant without its delay, the gust path, ``theta = q / s``); they are sampled exactly for held
inputs, each input with its own delay as whole samples plus the exact fractional remainder (the
interval split of :mod:`bench.plants.tf`), and closed with the discrete pilot. The loop is then
exact for held stick and gust samples: no Pade approximation.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg
import scipy.signal

from bench.checks import Param, check_table
from bench.errors import PlantError
from bench.noise import gauss_markov, split_samples
from bench.plants.base import Simulation

__all__ = ["Pilot", "PILOT_KINDS", "PILOT_PARAMS", "DiscretePilot", "crossover_gain",
           "resolve_gain", "remnant_draws", "airframe", "sampled", "closed_loop",
           "pilot_problems", "pilot_from_table", "flown_by", "STEPPED_KINDS"]

PILOT_KINDS = ("attitude",)
# the keys of [pilot] (the interface names first), their defaults (module docstring) and rules
PILOT_PARAMS = {p.name: p for p in (
    Param("kind", str, "attitude", "pitch-attitude tracking pilot", choices=PILOT_KINDS),
    Param("gain", float, None, "stick per unit of attitude; unset: chosen for crossover_rad_s",
          lo=0, lo_open=True),
    Param("delay_s", float, 0.25, "the pilot's time delay", lo=0, unit="s"),
    Param("lead_s", float, 1.0, "lead time constant", lo=0, unit="s"),
    Param("lag_s", float, 0.1, "lag time constant (> 0 when lead_s > 0)", lo=0, unit="s"),
    Param("remnant", float, 0.2, "remnant std over the RMS of the pilot's linear stick", lo=0),
    Param("remnant_bandwidth_rad_s", float, 10.0, "break frequency of the remnant's filter",
          lo=0, lo_open=True, unit="rad/s"),
    Param("crossover_rad_s", float, 2.0, "crossover frequency that sets an unset gain", lo=0,
          lo_open=True, unit="rad/s"),
)}


@dataclass(frozen=True)
class Pilot:
    """The pilot model's parameters (module docstring for the model and the defaults).

    ``gain`` is stick per unit of attitude (the unit of the plant's pitch-rate output times s);
    None: chosen for ``crossover_rad_s`` by :func:`resolve_gain`.
    """

    kind: str = PILOT_PARAMS["kind"].default
    gain: float | None = PILOT_PARAMS["gain"].default
    delay_s: float = PILOT_PARAMS["delay_s"].default
    lead_s: float = PILOT_PARAMS["lead_s"].default
    lag_s: float = PILOT_PARAMS["lag_s"].default
    remnant: float = PILOT_PARAMS["remnant"].default
    remnant_bandwidth_rad_s: float = PILOT_PARAMS["remnant_bandwidth_rad_s"].default
    crossover_rad_s: float = PILOT_PARAMS["crossover_rad_s"].default

    def __post_init__(self):
        values = {k: getattr(self, k) for k in PILOT_PARAMS if getattr(self, k) is not None}
        problems = _problems(values, "Pilot", "")
        if problems:
            raise ValueError("; ".join(problems))

    def frequency_response(self, omega_rad_s) -> np.ndarray:
        """The continuous ``Y_p(j omega)``, the delay exact (gain 1 while ``gain`` is None)."""
        s = 1j * np.asarray(omega_rad_s, dtype=float)
        gain = 1.0 if self.gain is None else self.gain
        return gain * (self.lead_s * s + 1) / (self.lag_s * s + 1) * np.exp(-s * self.delay_s)

    def discrete(self, dt: float) -> control.StateSpace:
        """The sampled pilot (module docstring): inputs ``[theta, remnant]``, output the pilot's
        stick, sample time ``dt``."""
        if self.gain is None:
            raise ValueError("Pilot.gain is None: resolve it first (resolve_gain)")
        m, f = split_samples(self.delay_s, dt)
        taps = np.zeros(m + 2)            # perceived = taps . [theta_k, theta_{k-1}, ...]
        taps[m] += 1.0 - f
        taps[m + 1] += f
        n_line = m + 1 if f > 0 else m    # past attitude samples kept
        taps = taps[: n_line + 1]
        if self.lead_s == 0.0 and self.lag_s == 0.0:
            ae, be, ce, de = (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
                              np.array([[self.gain]]))
        else:
            ae, be, ce, de, _ = scipy.signal.cont2discrete(
                scipy.signal.tf2ss(self.gain * np.array([self.lead_s, 1.0]), [self.lag_s, 1.0]),
                dt, method="foh")
        ne = ae.shape[0]
        a = np.zeros((n_line + ne, n_line + ne))
        b = np.zeros((n_line + ne, 2))
        if n_line:
            a[1:n_line, : n_line - 1] = np.eye(n_line - 1)
            b[0, 0] = 1.0
        # error = 0 - perceived attitude drives the equalisation
        a[n_line:, :n_line] = -be @ taps[None, 1:]
        a[n_line:, n_line:] = ae
        b[n_line:, 0] = -be[:, 0] * taps[0]
        c = np.concatenate([-de[0, 0] * taps[1:], ce[0]])[None, :]
        d = np.array([[-de[0, 0] * taps[0], 1.0]])
        return control.ss(a, b, c, d, dt, inputs=["theta", "remnant"], outputs=["pilot"])


def crossover_gain(pilot: Pilot, rate_response, omega_rad_s: float | None = None) -> float:
    """The gain that puts the pilot-attitude loop's crossover at ``omega_rad_s``.

    ``rate_response(omega)`` is the plant's pitch-rate response to the stick (``q/F_es``);
    the attitude response is ``q/F_es / (j omega)``. Returns
    ``1 / |Y_p(j w) / gain * q/F_es(j w) / (j w)|`` at ``w = omega_rad_s`` (default the pilot's
    ``crossover_rad_s``), for the continuous ``Y_p``.
    """
    w = pilot.crossover_rad_s if omega_rad_s is None else float(omega_rad_s)
    unit = dataclasses.replace(pilot, gain=1.0).frequency_response([w])[0]
    attitude = complex(np.asarray(rate_response(np.array([w])))[0]) / (1j * w)
    return float(1.0 / abs(unit * attitude))


def resolve_gain(pilot: Pilot, rate_response) -> Pilot:
    """``pilot`` with its gain set by :func:`crossover_gain` if it is None."""
    if pilot.gain is not None:
        return pilot
    return dataclasses.replace(pilot, gain=crossover_gain(pilot, rate_response))


def remnant_draws(rng: np.random.Generator, n: int, dt: float, pilot: Pilot) -> np.ndarray:
    """``n`` unit-std samples of the remnant's shape: white noise through the first-order
    ``1 / (s / remnant_bandwidth_rad_s + 1)``, in steady state (a Gauss-Markov process of
    correlation time ``1 / remnant_bandwidth_rad_s``, :func:`bench.noise.gauss_markov`)."""
    return gauss_markov(rng, n, dt, 1.0 / pilot.remnant_bandwidth_rad_s)


class DiscretePilot:
    """The sampled pilot stepped one sample at a time inside a plant's simulation loop.

    Each :meth:`step` takes the attitude sampled at ``t_k`` (before the stick of ``t_k`` acts;
    a perturbation from the trim attitude, in the unit the gain was resolved for) and returns
    the stick to hold over ``[t_k, t_k+1)``: pilot + ``remnant[k]`` + ``excitation[k]``.
    ``remnant`` is in stick units (e.g. ``pilot.remnant * rms * remnant_draws(...)`` with the RMS
    of a first run's pilot stick); both arrays default to zeros.

    Examples
    --------
    >>> p = DiscretePilot(Pilot(gain=2.0, delay_s=0.0, lead_s=0.0, lag_s=0.0), 0.1)
    >>> p.step(0.5)
    -1.0
    """

    def __init__(self, pilot: Pilot, dt: float, excitation=None, remnant=None):
        sys = pilot.discrete(dt)
        self._a, self._b, self._c, self._d = (np.asarray(m) for m in (sys.A, sys.B, sys.C,
                                                                       sys.D))
        self._excitation = None if excitation is None else np.asarray(excitation, dtype=float)
        self._remnant = None if remnant is None else np.asarray(remnant, dtype=float)
        self.reset()

    def reset(self) -> None:
        """Back to rest at sample 0."""
        self._x = np.zeros(self._a.shape[0])
        self._k = 0

    def step(self, theta_rad: float) -> float:
        """The stick for the interval starting at the current sample; advances one sample."""
        k = self._k
        n = 0.0 if self._remnant is None else float(self._remnant[k])
        r = 0.0 if self._excitation is None else float(self._excitation[k])
        inputs = np.array([theta_rad, n])
        pilot = float(self._c[0] @ self._x + self._d[0] @ inputs)
        self._x = self._a @ self._x + self._b @ inputs
        self._k = k + 1
        return pilot + r


def sampled(sys: control.StateSpace, dt: float, delays_s) -> control.StateSpace:
    """Exact sampling of a continuous system whose inputs are held over each sample and
    delayed by ``delays_s`` (one per input).

    A delay ``m dt + e`` splits each interval into a part of length ``e`` driven by sample
    ``k - m - 1`` and one of length ``dt - e`` driven by ``k - m`` (as :mod:`bench.plants.tf`);
    the past samples become states of a delay line. Outputs are sampled at ``t_k``; a
    feedthrough sees the input held at ``t_k - delay``.
    """
    a, b, c, d = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    n, n_in = b.shape
    if len(delays_s) != n_in or min(delays_s) < 0:
        raise ValueError(f"sampled: one delay >= 0 per input ({n_in}), got {list(delays_s)}")

    def integral(tau, bj):  # (exp(A tau), int_0^tau exp(A s) ds bj)
        big = np.zeros((n + 1, n + 1))
        big[:n, :n], big[:n, n:] = a * tau, bj[:, None] * tau
        ex = scipy.linalg.expm(big)
        return ex[:n, :n], ex[:n, n]

    phi = scipy.linalg.expm(a * dt)
    splits = [split_samples(float(t), dt) for t in delays_s]
    lines = [m + 1 if e > 0 else m for m, e in splits]
    offsets = np.concatenate([[n], n + np.cumsum(lines)]).astype(int)
    size = int(offsets[-1])
    ad, bd = np.zeros((size, size)), np.zeros((size, n_in))
    cd, dd = np.zeros((c.shape[0], size)), np.zeros((c.shape[0], n_in))
    ad[:n, :n] = phi
    cd[:, :n] = c

    def place(matrix, rows, j, lag, value):  # the term of input j, ``lag`` samples old
        if lag == 0:
            (bd if matrix is ad else dd)[rows, j] += value
        else:
            matrix[rows, offsets[j] + lag - 1] += value

    for j, (m, f) in enumerate(splits):
        e = f * dt
        phi_late, gamma_late = integral(dt - e, b[:, j])
        place(ad, slice(0, n), j, m, gamma_late)
        if e > 0:
            _, gamma_early = integral(e, b[:, j])
            place(ad, slice(0, n), j, m + 1, phi_late @ gamma_early)
        place(cd, slice(None), j, m + 1 if e > 0 else m, d[:, j])
        if lines[j]:
            o = offsets[j]
            bd[o, j] = 1.0
            ad[o + 1: o + lines[j], o: o + lines[j] - 1] = np.eye(lines[j] - 1)
    return control.ss(ad, bd, cd, dd, dt, inputs=sys.input_labels, outputs=sys.output_labels)


def _rational(tf: control.TransferFunction, inputs: str, outputs: str) -> control.StateSpace:
    return control.ss(tf, inputs=inputs, outputs=outputs)


def airframe(plant, gust_num, gust_den) -> tuple[control.StateSpace, float]:
    """Continuous ``[u_delayed, w_g] -> [q, theta]`` of the plant's rational part, and the
    plant's delay (``plant.to_control()``)."""
    stick, delay_s = plant.to_control()
    gust = control.tf(np.asarray(gust_num, dtype=float), np.asarray(gust_den, dtype=float))
    parts = [_rational(stick, "u", "q_stick"), _rational(gust, "wg", "q_gust"),
             control.summing_junction(["q_stick", "q_gust"], "q"),
             _rational(control.tf([1.0], [1.0, 0.0]), "q", "theta")]
    sys = control.interconnect(parts, inplist=["u", "wg"], outlist=["q", "theta"],
                               inputs=["u", "wg"], outputs=["q", "theta"])
    return sys, delay_s


def closed_loop(plant, pilot: Pilot, time_s, excitation, gust_m_s=None, gust_num=(0.0,),
                gust_den=(1.0,), rng: np.random.Generator | None = None) -> Simulation:
    """A linear plant flown by ``pilot`` holding attitude while ``excitation`` is injected.

    Parameters
    ----------
    plant : TfPlant
        Pitch rate per stick: ``to_control()`` (rational part and delay) and
        ``frequency_response``.
    pilot : Pilot
        Its gain None: resolved for its crossover on ``plant.frequency_response``.
    time_s, excitation : array
        The record's uniform time grid and the injected excitation (held samples).
    gust_m_s : array or None
        Vertical gust ``w_g`` (m/s) on the same grid, held samples; None for still air.
    gust_num, gust_den : sequence
        The gust path: pitch rate per m/s of ``w_g`` (polynomials, highest power first).
    rng : numpy.random.Generator or None
        Source of the remnant (``remnant_draws``); needed when ``pilot.remnant > 0``.

    Returns
    -------
    Simulation
        ``inputs`` the stick (pilot + remnant + excitation), ``outputs`` the pitch rate,
        ``hold = "zoh"``; ``channels``: ``excitation``, ``theta`` (attitude), ``pilot_stick``
        (the pilot's part with its remnant), ``remnant``, ``gust_m_s``; ``info``: the pilot's
        ``pilot_gain``.

    Raises
    ------
    PlantError
        If the sampled loop is unstable (the pilot's gain too high for the plant).
    """
    time_s = np.asarray(time_s, dtype=float)
    dt = float(time_s[1] - time_s[0])
    n = len(time_s)
    pilot = resolve_gain(pilot, plant.frequency_response)
    rational, delay_s = airframe(plant, gust_num, gust_den)
    aircraft = sampled(rational, dt, [delay_s, 0.0])
    stick = control.summing_junction(["pilot", "r"], "u")
    loop = control.interconnect([aircraft, pilot.discrete(dt), stick],
                                inplist=["r", "wg", "remnant"],
                                outlist=["q", "theta", "u", "pilot"],
                                inputs=["r", "wg", "remnant"],
                                outputs=["q", "theta", "u", "pilot"])
    radius = float(np.max(np.abs(np.linalg.eigvals(loop.A)))) if loop.nstates else 0.0
    if radius >= 1.0:
        raise PlantError(f"pilot loop unstable (largest closed-loop pole |z| = {radius:.4f}) "
                         f"with pilot.gain {pilot.gain:.4g}, delay_s {pilot.delay_s}: lower "
                         "pilot.gain or pilot.crossover_rad_s")
    r = np.asarray(excitation, dtype=float)
    if gust_m_s is not None and not np.any(gust_num):
        raise ValueError("closed_loop: a gust history needs the plant's gust path "
                         "(gust_num, gust_den)")
    wg = np.zeros(n) if gust_m_s is None else np.asarray(gust_m_s, dtype=float)
    remnant = np.zeros(n)
    if pilot.remnant > 0.0:
        if rng is None:
            raise ValueError("closed_loop: pilot.remnant > 0 needs rng")
        linear = _respond(loop, time_s, r, wg, remnant)[3]
        rms = float(np.sqrt(np.mean(np.square(linear))))
        remnant = pilot.remnant * rms * remnant_draws(rng, n, dt, pilot)
    q, theta, u, p = _respond(loop, time_s, r, wg, remnant)
    return Simulation(time_s=time_s, inputs=u, outputs=q, hold="zoh",
                      channels={"excitation": r, "theta": theta, "pilot_stick": p,
                                "remnant": remnant, "gust_m_s": wg},
                      info={"pilot_gain": float(pilot.gain)})


STEPPED_KINDS = ("jsbsim", "fmu")
"""Plant kinds whose own simulation steps the pilot (``plant.fly``); ``tf`` is closed exactly."""


def flown_by(plant, pilot: Pilot, time_s, excitation, rng: np.random.Generator | None = None,
             turbulence=None) -> Simulation:
    """A simulated plant (``plant.fly``) flown by ``pilot`` holding attitude while
    ``excitation`` is injected, in one realisation of ``turbulence`` (module docstring).

    Returns the plant's :class:`Simulation`: ``inputs`` the stick, ``outputs`` the plant's
    output; ``channels`` add ``excitation``, ``theta`` (perceived attitude perturbation),
    ``pilot_stick`` (the pilot's part with its remnant) and ``remnant``; ``info`` the
    ``pilot_gain``.
    """
    time_s = np.asarray(time_s, dtype=float)
    dt = float(time_s[1] - time_s[0])
    pilot = resolve_gain(pilot, plant.frequency_response)
    first = plant.fly(time_s, excitation, pilot, remnant=None, turbulence=turbulence)
    if pilot.remnant <= 0.0:
        return first
    if rng is None:
        raise ValueError("flown_by: pilot.remnant > 0 needs rng")
    rms = float(np.sqrt(np.mean(np.square(first.channels["pilot_stick"]))))
    remnant = pilot.remnant * rms * remnant_draws(rng, len(time_s), dt, pilot)
    return plant.fly(time_s, excitation, pilot, remnant=remnant, turbulence=turbulence)


def stepped_channels(pilot: Pilot, excitation, remnant, stick, theta) -> dict:
    """The pilot's channels of a stepped loop (:func:`flown_by`), on the record grid."""
    excitation = np.asarray(excitation, dtype=float)
    remnant = np.zeros_like(excitation) if remnant is None else np.asarray(remnant, float)
    return {"excitation": excitation, "theta": np.asarray(theta, dtype=float),
            "pilot_stick": np.asarray(stick, dtype=float) - excitation, "remnant": remnant}


def _respond(loop, time_s, r, wg, remnant):
    out = control.forced_response(loop, timepts=time_s, inputs=np.vstack([r, wg, remnant]))
    return tuple(np.asarray(out.outputs[i]) for i in range(4))


def _problems(table: dict, where: str, field: str) -> list[str]:
    problems = check_table(where, field, table, PILOT_PARAMS)
    lead = table.get("lead_s", PILOT_PARAMS["lead_s"].default)
    lag = table.get("lag_s", PILOT_PARAMS["lag_s"].default)
    valid = not any(PILOT_PARAMS[k].problem(v) for k, v in (("lead_s", lead), ("lag_s", lag)))
    if valid and lead > 0 and lag == 0:
        name = f"{field}.lag_s" if field else "lag_s"
        problems.append(f"{where}: {name}: must be > 0 when lead_s > 0 (the pilot's lead-lag "
                        "must be proper)")
    return problems


def pilot_problems(table: dict, where: str, field: str = "pilot") -> list[str]:
    """Every problem of a ``[pilot]`` table, one line each."""
    if not isinstance(table, dict):
        return [f"{where}: {field}: must be a table, got {table!r}"]
    return _problems(table, where, field)


def pilot_from_table(table: dict) -> Pilot:
    """A :class:`Pilot` from a table :func:`pilot_problems` accepted."""
    return Pilot(**{k: PILOT_PARAMS[k].coerce(v) for k, v in table.items()})
