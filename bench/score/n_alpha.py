"""n/alpha for the CAP criterion: one source for studies, ``tune``, ``identify`` and reports.

MIL-F-8785C 6.2 (used by MIL-STD-1797A 4.2.1.2) defines n/alpha as the steady-state change in
normal acceleration per unit change in angle of attack for an incremental elevator deflection at
constant speed. It is an airframe property of the flight condition, taken in this order:

1. ``flight_condition.n_alpha_g_per_rad`` where given (source ``"flight_condition"``);
2. the plant's own steady state (:func:`plant_n_alpha`, computed once per plant and cached):

   - an FMU plant with a linear reference model whose states include ``alpha`` and ``q``: the
     steady state ``x = -A^-1 B`` of that model; with speed constant the flight path turns at
     the pitch rate, so ``n/alpha = V q_ss / (g alpha_ss)`` (source ``"plant steady state"``);
   - a JSBSim plant: a steady pull-up trim (JSBSim ``tPullup``) at the plant's speed and
     altitude, ``accelerations/Nz`` (load factor at the c.g.) and ``aero/alpha-rad`` increments
     from the level trim (:meth:`bench.plants.jsbsim.JsbsimPlant.steady_n_alpha`);

3. else V / (g T_theta2) from the LOES's own 1/T_theta2 (source ``"airspeed"``), the
   short-period approximation, with its caveat: 1/T_theta2 is poorly determined from a pitch-rate
   record alone, so this n/alpha scatters from fit to fit.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.score.verdict import n_alpha_from_airspeed

__all__ = ["SOURCES", "AIRSPEED_CAVEAT", "NAlpha", "n_alpha", "plant_n_alpha",
           "reference_n_alpha", "flight_condition_doc", "slope_n_alpha", "record_n_alpha"]

SOURCES = ("flight_condition", "plant steady state", "airspeed")
AIRSPEED_CAVEAT = ("V / (g T_theta2) from the LOES's own 1/T_theta2 (short-period "
                   "approximation; 1/T_theta2 from q alone is poorly determined)")
_G_M_S2 = 9.80665
_CACHE: dict[object, NAlpha | None] = {}


@dataclass(frozen=True)
class NAlpha:
    """An n/alpha and where it came from.

    Attributes
    ----------
    value_g_per_rad : float
        n/alpha in g/rad.
    source : str
        One of :data:`SOURCES`.
    detail : str
        How it was obtained (for reports).
    """

    value_g_per_rad: float
    source: str
    detail: str

    @property
    def value(self) -> float:
        """``value_g_per_rad``."""
        return self.value_g_per_rad

    def to_dict(self) -> dict:
        """``{"n_alpha_g_per_rad", "n_alpha_source", "n_alpha_detail"}``."""
        return {"n_alpha_g_per_rad": self.value_g_per_rad, "n_alpha_source": self.source,
                "n_alpha_detail": self.detail}


def n_alpha(flight_condition: dict | None, plant=None,
            inv_t_theta2_rad_s: float | None = None) -> NAlpha:
    """The n/alpha of a flight condition, in the order of the module docstring.

    Parameters
    ----------
    flight_condition : dict or None
        ``n_alpha_g_per_rad`` (with an optional ``n_alpha_source``, ``n_alpha_detail`` kept from
        an earlier call) and ``airspeed_m_s``.
    plant : object, optional
        The plant, for its steady state (:func:`plant_n_alpha`).
    inv_t_theta2_rad_s : float, optional
        1/T_theta2 of the LOES, for the last resort V / (g T_theta2).

    Returns
    -------
    NAlpha

    Raises
    ------
    bench.score.verdict.VerdictInputError
        No source applies (no n/alpha, no plant steady state, no airspeed or 1/T_theta2 <= 0).

    Examples
    --------
    >>> n_alpha({"n_alpha_g_per_rad": 3.2}).source
    'flight_condition'
    >>> round(n_alpha({"airspeed_m_s": 61.3}, inv_t_theta2_rad_s=0.5).value, 4)
    3.1254
    """
    fc = flight_condition or {}
    given = fc.get("n_alpha_g_per_rad")
    if given is not None:
        source = fc.get("n_alpha_source")
        if source in SOURCES:
            return NAlpha(float(given), source, fc.get("n_alpha_detail") or source)
        return NAlpha(float(given), "flight_condition", "given in [plant.flight_condition]")
    if plant is not None:
        steady = plant_n_alpha(plant, fc.get("airspeed_m_s"))
        if steady is not None:
            return steady
    value = n_alpha_from_airspeed(fc.get("airspeed_m_s"), inv_t_theta2_rad_s)
    return NAlpha(value, "airspeed", AIRSPEED_CAVEAT)


def plant_n_alpha(plant, airspeed_m_s: float | None = None) -> NAlpha | None:
    """The plant's steady-state n/alpha (module docstring, item 2), cached per plant; None if
    the plant has no way to give it (a transfer-function plant, an FMU without a reference model
    with ``alpha`` and ``q`` states)."""
    key = _plant_key(plant)
    if key is not None and key in _CACHE:
        return _CACHE[key]
    result = None
    steady = getattr(plant, "steady_n_alpha", None)
    if callable(steady):
        value, detail = steady()
        result = NAlpha(float(value), "plant steady state", detail)
    elif getattr(plant, "reference", None) is not None and getattr(plant, "reference_path", None):
        if not getattr(plant, "reference_mismatch", None):
            result = reference_n_alpha(plant.reference_path, airspeed_m_s)
    if key is not None:
        _CACHE[key] = result
    return result


def reference_n_alpha(path, airspeed_m_s: float | None = None) -> NAlpha | None:
    """Steady-state n/alpha of a linear reference model file (``bench.plants.fmu``).

    ``n/alpha = V q_ss / (g alpha_ss)`` with ``x_ss = -A^-1 B`` of ``[state_space]`` and the
    ``states`` named ``alpha`` and ``q``; V from ``airspeed_m_s`` or the file's
    ``[parameters] airspeed_m_s``. None when the file lacks any of these.

    Examples
    --------
    >>> round(reference_n_alpha("models/fmu/pitch_fbw/reference.toml").value, 2)  # doctest: +SKIP
    22.22
    """
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    states = data.get("states") or []
    ss = data.get("state_space") or {}
    speed = airspeed_m_s if airspeed_m_s is not None else (
        data.get("parameters") or {}).get("airspeed_m_s")
    if "alpha" not in states or "q" not in states or "A" not in ss or "B" not in ss or not speed:
        return None
    x = -np.linalg.solve(np.asarray(ss["A"], dtype=float), np.asarray(ss["B"], dtype=float))
    alpha, q = float(x[states.index("alpha"), 0]), float(x[states.index("q"), 0])
    if alpha == 0 or not math.isfinite(q / alpha) or q / alpha <= 0:
        return None
    value = float(speed) * q / (_G_M_S2 * alpha)
    return NAlpha(value, "plant steady state",
                  f"steady state of the linear reference model {Path(path).name}: "
                  f"V q / (g alpha) at V = {float(speed):g} m/s")


def flight_condition_doc(plant) -> dict | None:
    """The plant's flight condition as a JSON-able dict for the verdicts (None without one).

    Keys as in ``[plant.flight_condition]`` (``class``, not ``aircraft_class``); where the table
    gives no n/alpha and the plant has a steady state, ``n_alpha_g_per_rad`` is the plant's with
    ``n_alpha_source`` and ``n_alpha_detail`` (:func:`plant_n_alpha`); otherwise it stays None
    and each LOES gets V / (g T_theta2).
    """
    fc = getattr(plant, "flight_condition", None)
    if fc is None:
        return None
    doc = dataclasses.asdict(fc)
    doc["class"] = doc.pop("aircraft_class", None)
    if doc.get("n_alpha_g_per_rad") is not None:
        doc.update(n_alpha(doc).to_dict())
    else:
        steady = plant_n_alpha(plant, doc.get("airspeed_m_s"))
        if steady is not None:
            doc.update(steady.to_dict())
    return doc


def slope_n_alpha(nz, alpha_rad) -> float | None:
    """n/alpha (g/rad) as the least-squares slope of the nz perturbation on the alpha
    perturbation (from their first samples); None when alpha does not move or the slope is not
    positive (MIL-STD-1797A 4.2.1.2 allows n/alpha from measured nz and alpha)."""
    nz = np.asarray(nz, dtype=float)
    alpha = np.asarray(alpha_rad, dtype=float)
    d_nz, d_alpha = nz - nz[0], alpha - alpha[0]
    denom = float(d_alpha @ d_alpha)
    if denom <= 0:
        return None
    slope = float(d_alpha @ d_nz) / denom
    return slope if slope > 0 else None


def record_n_alpha(nz, alpha, alpha_unit: str, nz_name: str, alpha_name: str) -> NAlpha | None:
    """:func:`slope_n_alpha` of a record's columns (``alpha_unit`` "rad" or "deg"), with the
    caveat that it is a transient, not MIL-F-8785C 6.2's steady state; None without a slope."""
    scale = math.pi / 180 if alpha_unit == "deg" else 1.0
    value = slope_n_alpha(nz, np.asarray(alpha, dtype=float) * scale)
    if value is None:
        return None
    return NAlpha(value, "measured",
                  f"measured: least-squares slope of {nz_name!r} on {alpha_name!r} "
                  f"({alpha_unit}) over the record, a transient (not MIL-F-8785C 6.2's steady "
                  "state at constant speed)")


def _plant_key(plant):
    describe = getattr(plant, "describe", None)
    return repr(describe()) if callable(describe) else None
