"""Pitch-attitude bandwidth and phase delay, and Gibson's attitude dropback: the LOES-free
cross-checks of a short-term pitch verdict.

Bandwidth (MIL-STD-1797A 4.2.1.2 and its Appendix A discussion, the bandwidth criterion of Hoh,
Mitchell et al.; the procedure as explained in NASA-CR-179654, Peahl, Kolkailah & Sandlin 1986,
pp. 8-9, and in C. Regan's MIL-STD-1797A BandwidthEst.m, 2006). From the frequency response of
pitch attitude to stick, ``theta/Fes = (q/Fes) / s``:

- ``omega_180_rad_s``: the lowest frequency where the phase, unwrapped from the low-frequency
  end, reaches -180 deg;
- ``omega_bw_phase_rad_s``: the lowest frequency where the phase reaches -135 deg (45 deg phase
  margin);
- ``omega_bw_gain_rad_s``: the frequency below ``omega_180`` where the gain is 6 dB above the
  gain at ``omega_180`` (6 dB gain margin);
- ``omega_bw_rad_s`` = the lesser of the two;
- ``tau_p_s = -(phi(2 omega_180) + 180 deg) / (57.3 * 2 omega_180)``, phi in deg (57.3 is the
  standard's deg per rad; 180/pi is used).

Between grid points gain (dB) and phase (deg) are interpolated linearly in log frequency.

Levels. The Level boundaries in the (omega_BW, tau_p) plane are those of MIL-STD-1797A Appendix A
("Bandwidth requirements"). No checkable transcription of them was found: the one found (C.
Regan's BandwidthCrit.m, 2006) gives Category A only, no Level 3, is marked "TODO: Check these
values" and its Level 1 polygon closes along a line on which tau_p falls as omega_BW grows. As
with the omega_sp T_theta2 limits (``bench.score.verdict``), no Level is guessed: the values are
reported with ``level = None`` and :data:`NO_BANDWIDTH_LEVEL` as the reason.

Dropback (Gibson, "Development of a methodology for excellence in handling qualities design for
fly by wire aircraft", Cranfield 1999; the definition as explained by Hendarko, ICAS 2002 paper
533). A step of stick held until the pitch rate is steady, then released: the attitude dropback
``DB`` is the attitude when the stick is released minus the steady attitude after it (positive:
the nose drops back), normalised by the steady pitch rate, ``DB/q_ss`` in s; ``q_peak/q_ss`` is
the pitch-rate overshoot ratio of the step. For the LOES ``(b1 s + b0) / (s^2 + a1 s + a0)
e^(-tau s)`` held long enough, ``DB/q_ss = T_theta2 - 2 zeta/omega - tau``: the attitude ramp
lags the stick by ``2 zeta/omega - T_theta2`` (``-G'(0)/G(0)``) plus the delay; with ``tau = 0``
this is Gibson's ``T_theta2 - 2 zeta_sp/omega_sp``.

Gibson's region. Gibson grades no Levels: his figure (DB/q_ss against q_peak/q_ss) draws a
satisfactory region for precision pitch tracking. Its corners here, (DB/q_ss, q_peak/q_ss) =
(0, 1), (0, 3), (0.06, 3), (0.3, 1), are a transcription in public TU Delft AE4301 F-16 control
design code, not Gibson's printed figure; another transcription of the same course draws the
upper edge from (0.08, 3) to (0.3, 0). Hendarko gives the acceptable q_peak/q_ss range 1-3 and
Gibson's later preference for zero dropback. Region membership is reported, not a Level, and
only where the region applies: Gibson drew it for precision pitch tracking, i.e. Category A
(:data:`GIBSON_CATEGORIES`); for another category (or none given) the values are reported with
``in_region`` None and "region not applicable".
"""

from __future__ import annotations

import cmath
import math

import numpy as np
import scipy.signal

__all__ = ["NO_BANDWIDTH_LEVEL", "GIBSON_REGION", "GIBSON_CATEGORIES", "gibson_applicability",
           "pitch_bandwidth", "loes_bandwidth",
           "dropback", "loes_dropback", "gibson_region", "pitch_criteria", "DENSE_GRID_RAD_S",
           "PLANT_GRID_HIGH_RAD_S", "plant_grid"]

NO_BANDWIDTH_LEVEL = ("no Level: MIL-STD-1797A Appendix A's bandwidth boundaries were not found "
                      "in a checkable transcription (bench/score/bandwidth.py)")

# (DB/q_ss s, q_peak/q_ss) corners of the satisfactory region, counter-clockwise (module text)
GIBSON_REGION = ((0.0, 1.0), (0.3, 1.0), (0.06, 3.0), (0.0, 3.0))
# the flight-phase categories Gibson's region is drawn for: up-and-away precision tracking
GIBSON_CATEGORIES = ("A",)

# grid on which a known response (a LOES) is evaluated: 0.01-300 rad/s, 3000 log-spaced points
DENSE_GRID_RAD_S = np.logspace(-2.0, math.log10(300.0), 3000)
DENSE_GRID_RAD_S.setflags(write=False)

# upper end of a plant's bandwidth grid: omega_180 of a fighter's attitude response lies below
# ~30 rad/s, so 2 omega_180 (tau_p) is inside it; a plant beyond it reports why (no tau_p)
PLANT_GRID_HIGH_RAD_S = 100.0
PLANT_GRID_POINTS = 400


def plant_grid(band_rad_s) -> np.ndarray:
    """The grid a plant's bandwidth is measured on: log-spaced from the band's low end to
    :data:`PLANT_GRID_HIGH_RAD_S` (beyond the truth's band, which need not reach 2 omega_180)."""
    low = float(band_rad_s[0])
    high = max(PLANT_GRID_HIGH_RAD_S, 10.0 * float(band_rad_s[1]))
    return np.logspace(math.log10(low), math.log10(high), PLANT_GRID_POINTS)

_PHASE_MARGIN_DEG = 45.0
_GAIN_MARGIN_DB = 6.0
# the hold of the step lasts this many time constants of the slowest pole: q is then within
# e^-20 of its steady value, so DB/q_ss is the long-hold value to that accuracy
_HOLD_TIME_CONSTANTS = 20.0
_SAMPLES = 20001


def pitch_bandwidth(omega_rad_s, q_response) -> dict:
    """Bandwidth and phase delay of pitch attitude from a pitch-rate frequency response.

    Parameters
    ----------
    omega_rad_s : array_like
        Increasing frequencies (rad/s), > 0.
    q_response : array_like of complex
        ``q/Fes`` at ``omega_rad_s`` (attitude is ``q / (j omega)``).

    Returns
    -------
    dict
        ``omega_180_rad_s``, ``omega_bw_phase_rad_s``, ``omega_bw_gain_rad_s``,
        ``omega_bw_rad_s``, ``limited_by`` ("phase" or "gain"), ``tau_p_s``, ``level`` (None)
        with ``level_reason``, ``grid_rad_s`` ([first, last, points]); a quantity that cannot be
        formed is None with its reason in ``reasons``.

    Examples
    --------
    >>> w = np.logspace(-2, 2, 2000)
    >>> out = pitch_bandwidth(w, np.exp(-0.1j * w))  # theta/Fes = e^(-0.1 s) / s
    >>> round(out["omega_180_rad_s"], 3), round(out["tau_p_s"], 4)
    (15.708, 0.05)
    """
    omega = np.asarray(omega_rad_s, dtype=float)
    h = np.asarray(q_response, dtype=complex)
    if omega.ndim != 1 or omega.size < 2 or omega.shape != h.shape:
        raise ValueError(f"omega_rad_s and q_response must be 1-D of one length >= 2, got "
                         f"shapes {omega.shape} and {h.shape}")
    if not (np.all(np.isfinite(omega)) and np.all(omega > 0) and np.all(np.diff(omega) > 0)):
        raise ValueError("omega_rad_s must be finite, > 0 and increasing")
    out = {"omega_180_rad_s": None, "omega_bw_phase_rad_s": None, "omega_bw_gain_rad_s": None,
           "omega_bw_rad_s": None, "limited_by": None, "tau_p_s": None, "level": None,
           "level_reason": NO_BANDWIDTH_LEVEL,
           "grid_rad_s": [float(omega[0]), float(omega[-1]), int(omega.size)], "reasons": []}
    if not np.all(np.isfinite(h) & (h != 0)):
        out["reasons"].append("the response is not finite and nonzero at every frequency")
        return out
    theta = h / (1j * omega)
    phase = np.degrees(np.unwrap(np.angle(theta)))
    gain_db = 20.0 * np.log10(np.abs(theta))
    if not -180.0 < phase[0] < 0.0:
        out["reasons"].append(
            f"the phase of theta/Fes at {omega[0]:.3g} rad/s is {phase[0]:.1f} deg, not in "
            "(-180, 0): not an attitude response to a nose-up stick")
        return out
    log_w = np.log(omega)
    w180 = _first_crossing(log_w, phase, -180.0)
    w135 = _first_crossing(log_w, phase, -180.0 + _PHASE_MARGIN_DEG)
    out["omega_bw_phase_rad_s"] = w135
    if w180 is None:
        out["reasons"].append(f"the phase of theta/Fes does not reach -180 deg below "
                              f"{omega[-1]:.3g} rad/s: no omega_180, no gain bandwidth or tau_p")
        if w135 is not None:
            out.update(omega_bw_rad_s=w135, limited_by="phase")
        return out
    out["omega_180_rad_s"] = w180
    g180 = float(np.interp(math.log(w180), log_w, gain_db))
    below = omega < w180
    wgain = _last_crossing(np.append(log_w[below], math.log(w180)),
                           np.append(gain_db[below], g180), g180 + _GAIN_MARGIN_DB)
    out["omega_bw_gain_rad_s"] = wgain
    if wgain is None:
        out["reasons"].append(f"the gain does not rise 6 dB above its value at omega_180 "
                              f"between {omega[0]:.3g} rad/s and omega_180")
    candidates = [(w, name) for w, name in ((w135, "phase"), (wgain, "gain")) if w is not None]
    if candidates:
        out["omega_bw_rad_s"], out["limited_by"] = min(candidates)
    if 2.0 * w180 > omega[-1]:
        out["reasons"].append(f"2 omega_180 = {2 * w180:.3g} rad/s lies beyond the response's "
                              f"{omega[-1]:.3g} rad/s: no tau_p")
    else:
        phi2 = float(np.interp(math.log(2.0 * w180), log_w, phase))
        out["tau_p_s"] = -math.radians(phi2 + 180.0) / (2.0 * w180)
    return out


def loes_bandwidth(theta, omega_rad_s=DENSE_GRID_RAD_S) -> dict:
    """:func:`pitch_bandwidth` of the LOES ``theta = [b1, b0, a1, a0, tau_s]``."""
    from bench import loes

    omega = np.asarray(omega_rad_s, dtype=float)
    return pitch_bandwidth(omega, loes.response(np.asarray(theta, dtype=float), omega))


def dropback(num, den, delay_s: float = 0.0, hold_s: float | None = None) -> dict:
    """Gibson's dropback and pitch-rate overshoot of ``q/Fes = num/den e^(-delay_s s)``.

    Parameters
    ----------
    num, den : array_like
        Polynomial coefficients of ``q/Fes``, highest power first; ``den`` stable.
    delay_s : float, optional
        Pure delay (s), >= 0.
    hold_s : float, optional
        How long the step is held; default twenty time constants of the slowest pole plus the
        delay (the long-hold value to e^-20).

    Returns
    -------
    dict
        ``db_over_qss_s`` (DB/q_ss, s), ``qpeak_over_qss``, ``hold_s``, ``in_region``
        (:func:`gibson_region`), ``region_reason``; or ``{"db_over_qss_s": None, "reason": ...}``
        for an unstable response or one without a steady pitch rate.

    Examples
    --------
    >>> out = dropback([2.0, 1.0], [1.0, 1.0])  # q/Fes = (2 s + 1) / (s + 1)
    >>> round(out["db_over_qss_s"], 4), round(out["qpeak_over_qss"], 4)
    (1.0, 2.0)
    """
    num = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)), "f")
    if not (num.size and den.size and np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise ValueError("num and den must be finite, nonzero polynomials")
    if not (math.isfinite(delay_s) and delay_s >= 0.0):
        raise ValueError(f"delay_s must be finite and >= 0, got {delay_s!r}")
    poles = np.roots(den)
    if poles.size and np.max(poles.real) >= 0.0:
        return {"db_over_qss_s": None, "qpeak_over_qss": None,
                "reason": "unstable or marginal q/Fes: no steady pitch rate to hold"}
    q_ss = num[-1] / den[-1]
    if q_ss == 0.0 or num.size > den.size:
        return {"db_over_qss_s": None, "qpeak_over_qss": None,
                "reason": "q/Fes has no finite nonzero steady state"}
    if hold_s is None:
        slowest = np.min(-poles.real) if poles.size else 1.0
        hold_s = _HOLD_TIME_CONSTANTS / slowest + delay_s
    if not hold_s > delay_s:
        raise ValueError(f"hold_s must exceed delay_s {delay_s:g}, got {hold_s!r}")
    t = np.linspace(0.0, hold_s - delay_s, _SAMPLES)
    _, q_step = scipy.signal.step((num, den), T=t)
    _, theta_step = scipy.signal.step((num, np.polymul(den, [1.0, 0.0])), T=t)
    db = theta_step[-1] / q_ss - hold_s  # attitude at release minus steady attitude, / q_ss
    qpeak = float(np.max(q_step / q_ss))
    if not (math.isfinite(db) and math.isfinite(qpeak)):  # a pole all but on the axis
        return {"db_over_qss_s": None, "qpeak_over_qss": None, "hold_s": float(hold_s),
                "reason": f"the step response is not finite over the {hold_s:.3g} s hold "
                          "(a pole all but on the imaginary axis): no steady pitch rate"}
    inside, why = gibson_region(db, qpeak)
    return {"db_over_qss_s": float(db), "qpeak_over_qss": qpeak, "hold_s": float(hold_s),
            "in_region": inside, "region_reason": why}


# beyond a hold of a day no steady pitch rate is reached that a pilot could hold: the closed
# form would still give a number (a1 ~ 1e-87: a hold of 1e87 s); the simulated dropback says why
_CLOSED_FORM_MAX_HOLD_S = 86400.0


def loes_dropback(theta) -> dict:
    """:func:`dropback` of the LOES ``theta = [b1, b0, a1, a0, tau_s]``, in closed form.

    With distinct stable poles ``p_i`` the step response is ``q(t) = q_ss + sum_i r_i e^(p_i t)``,
    ``r_i = N(p_i) / (p_i D'(p_i))`` (partial fractions), and the attitude its integral, so
    ``DB/q_ss = -tau + sum_i r_i (e^(p_i T) - 1) / (p_i q_ss)`` at the hold ``T`` of
    :func:`dropback`: ``T_theta2 - 2 zeta/omega - tau`` (module docstring) but for the
    ``e^-20`` remainder :func:`dropback` keeps. ``q_peak/q_ss`` is the maximum of that response
    on :func:`dropback`'s time grid. A double pole, an unstable one or no steady state goes to
    :func:`dropback`.
    """
    b1, b0, a1, a0, tau = (float(x) for x in theta)
    tau = max(tau, 0.0)
    disc = cmath.sqrt(a1 * a1 - 4.0 * a0)
    if not (all(math.isfinite(x) for x in (b1, b0, a1, a0, tau)) and a1 > 0 and a0 > 0
            and b0 != 0 and abs(disc) > 1e-6 * max(a1, math.sqrt(a0))):
        return dropback([b1, b0], [1.0, a1, a0], tau)
    poles = np.array([(-a1 + disc) / 2.0, (-a1 - disc) / 2.0])
    q_ss = b0 / a0
    res = (b1 * poles + b0) / (poles * (poles - poles[::-1]))
    hold_s = _HOLD_TIME_CONSTANTS / float(np.min(-poles.real)) + tau
    if hold_s > _CLOSED_FORM_MAX_HOLD_S:  # a pole all but on the axis: dropback's own verdict
        return dropback([b1, b0], [1.0, a1, a0], tau)
    t = np.linspace(0.0, hold_s - tau, _SAMPLES)
    if disc.imag != 0:  # a conjugate pair: the two terms are conjugates
        q_step = q_ss + 2.0 * (res[0] * np.exp(poles[0] * t)).real
    else:
        q_step = q_ss + (res[0] * np.exp(poles[0].real * t)
                         + res[1] * np.exp(poles[1].real * t)).real
    late = np.exp(poles * (hold_s - tau))
    db = -tau + float(np.sum(res * (late - 1.0) / poles).real) / q_ss
    qpeak = float(np.max(q_step / q_ss))
    inside, why = gibson_region(db, qpeak)
    return {"db_over_qss_s": float(db), "qpeak_over_qss": qpeak, "hold_s": float(hold_s),
            "in_region": inside, "region_reason": why}


def gibson_region(db_over_qss_s: float, qpeak_over_qss: float) -> tuple[bool, str]:
    """Whether ``(DB/q_ss, q_peak/q_ss)`` lies in :data:`GIBSON_REGION` (edges inclusive), and
    which edge it is beyond when not."""
    db, qr = float(db_over_qss_s), float(qpeak_over_qss)
    (x0, y0), (x1, y1) = GIBSON_REGION[1], GIBSON_REGION[2]
    db_max = x0 + (x1 - x0) * (qr - y0) / (y1 - y0)
    if db < 0.0:
        return False, "negative dropback: the attitude keeps rising after the release"
    if qr > GIBSON_REGION[2][1]:
        return False, f"pitch-rate overshoot ratio above {GIBSON_REGION[2][1]:g}"
    if db > db_max:
        return False, (f"dropback above the region's edge ({db_max:.3g} s at this overshoot "
                       "ratio): abrupt, bobble-prone attitude response")
    return True, "inside the satisfactory region"


def gibson_applicability(result: dict, category: str | None) -> dict:
    """``result`` of :func:`dropback` with the region judged only where it applies.

    For a category outside :data:`GIBSON_CATEGORIES` (or None) the dropback values stay and
    ``in_region`` becomes None with ``region_reason`` "region not applicable: ...".
    """
    if result.get("db_over_qss_s") is None or category in GIBSON_CATEGORIES:
        return result
    where = f"Category {category}" if category else "no category given"
    return {**result, "in_region": None,
            "region_reason": ("region not applicable: Gibson's satisfactory region is for "
                              f"Category A precision pitch tracking ({where})")}


def pitch_criteria(theta, plant=None, band_rad_s=None, category: str | None = None) -> dict:
    """Bandwidth and dropback of a LOES, and the bandwidth of a plant response beside it.

    Parameters
    ----------
    theta : array_like
        The LOES ``[b1, b0, a1, a0, tau_s]``.
    plant : tuple, optional
        ``(omega_rad_s, q_response)`` of the plant (or a record), judged by
        :func:`pitch_bandwidth` on its own grid.
    band_rad_s : tuple, optional
        The band the LOES was fitted over: a bandwidth frequency above it is the LOES's
        extrapolation, not the data's, and ``loes_bandwidth["extrapolated"]`` says so.
    category : str or None, optional
        Flight-phase category: Gibson's region is judged for Category A only
        (:func:`gibson_applicability`).

    Returns
    -------
    dict
        ``loes_bandwidth``, ``loes_dropback`` and, with ``plant``, ``plant_bandwidth``; a LOES
        that is not finite gets ``{"reason": ...}`` for both of its entries.
    """
    theta = np.asarray(theta, dtype=float)
    out = {}
    if np.all(np.isfinite(theta)):
        with np.errstate(all="ignore"):
            out["loes_bandwidth"] = loes_bandwidth(theta)
            out["loes_dropback"] = gibson_applicability(loes_dropback(theta), category)
        if band_rad_s is not None:
            out["loes_bandwidth"]["extrapolated"] = _beyond(out["loes_bandwidth"],
                                                            float(band_rad_s[1]))
    else:
        out["loes_bandwidth"] = out["loes_dropback"] = {"reason": "no finite LOES"}
    if plant is not None:
        out["plant_bandwidth"] = pitch_bandwidth(*plant)
    return out


def _beyond(result: dict, high_rad_s: float) -> str | None:
    """Which frequency the bandwidth result uses above ``high_rad_s`` (None if none)."""
    w180 = result.get("omega_180_rad_s")
    for name, w in (("omega_BW", result.get("omega_bw_rad_s")), ("omega_180", w180),
                    ("2 omega_180", 2 * w180 if w180 is not None else None)):
        if w is not None and w > high_rad_s:
            return f"{name} = {w:.3g} rad/s is above the fit band's {high_rad_s:g} rad/s"
    return None


def _first_crossing(log_w, y, level):
    """Lowest frequency where ``y`` first reaches ``level`` from above (None if never)."""
    idx = np.flatnonzero(y <= level)
    if idx.size == 0 or idx[0] == 0:
        return None
    i = idx[0]
    return float(math.exp(np.interp(level, [y[i], y[i - 1]], [log_w[i], log_w[i - 1]])))


def _last_crossing(log_w, y, level):
    """Frequency where ``y`` last falls below ``level`` (its last point is below; None if
    ``y`` never reaches ``level``)."""
    idx = np.flatnonzero(y >= level)
    if idx.size == 0:
        return None
    i = idx[-1]
    return float(math.exp(np.interp(level, [y[i + 1], y[i]], [log_w[i + 1], log_w[i]])))
