"""Sign conventions and units of recorded signals, declared by the user and checked (issue 23).

Real records come with their own conventions, which the bench does not guess:

- **Input sign.** The pitch LOES ``q/F_es`` of MIL-STD-1797A has a positive gain for a stick
  or elevator positive *nose up*. SIDPAC's and NASA's elevator convention is trailing edge down
  positive, i.e. *nose down* (Klein & Morelli, *Aircraft System Identification*, 2006, ch. 3);
  ``--input-scale -1`` declares it. The bench reports the scale it used and warns when the
  record's own low-frequency phase of Y/U (:func:`low_frequency_phase_deg`) is beyond 90 deg,
  which says the input, as scaled, is nose-down positive.
- **Accelerometers.** A body-axis accelerometer ``a_z`` (g) is positive *down*: about -1 in
  level flight (Klein & Morelli ch. 3, body axes). The forms' ``nz`` is the normal load factor,
  positive *up* (MIL-STD-1797A 4.2.1.2): ``nz = -a_z``. ``--accel-axis az`` declares a column of
  the first kind; ``nz`` (the default) one of the second.
- **Sensor station.** An accelerometer ``x_a`` metres ahead of the centre of gravity also
  measures the pitch acceleration: ``nz_sensor = nz_cg + x_a qdot / g`` (rigid body, small
  angles; Klein & Morelli ch. 3's accelerometer position correction), so
  ``nz_cg = nz_sensor - x_a qdot / g`` with ``qdot`` differentiated from the record's pitch rate
  (``numpy.gradient``, second order). Unknown station: no correction, and the report says so.
- **Units of each output.** Every output a form fits is a quantity with a unit kind
  (:data:`OUTPUT_KINDS`: a rate in rad/s, an acceleration in g, an angle in rad); a unit of
  another kind for it (an angle or an acceleration for a rate output) is an error naming the
  column.
"""

from __future__ import annotations

import math

import numpy as np

from bench.errors import DataError

__all__ = ["OUTPUT_KINDS", "ACCEL_AXES", "G0", "unit_kind_problem", "accel_to_nz", "form_units",
           "describe", "warnings",
           "station_correction", "low_frequency_phase_deg", "input_sign_warning"]

G0 = 9.80665  # standard gravity, m/s^2 (ISO 80000-3)
# the unit each output of the LOES forms is fitted in (bench.forms' output names)
OUTPUT_KINDS = {"q": "rad/s", "p": "rad/s", "r": "rad/s", "nz": "g", "beta": "rad"}
ACCEL_AXES = ("nz", "az")  # nz: load factor, positive up; az: body z acceleration, positive down
NOSE_DOWN_PHASE_DEG = 90.0  # |phase| beyond this at the band's low end: a reversed input sign


def unit_kind_problem(form_output: str, target: str | None, column: str, path) -> str | None:
    """A one-line error when ``column`` (converted to ``target``) cannot be the form's output
    ``form_output``; None when it can or when either is unknown."""
    want = OUTPUT_KINDS.get(form_output)
    if want is None or target is None or target == want:
        return None
    what = {"rad/s": "a rate", "g": "an acceleration", "rad": "an angle"}
    return (f"{path}: --output {column!r}: its unit is {what.get(target, target)} ({target}), "
            f"but the form's output {form_output!r} is {what.get(want, want)} ({want})")


def accel_to_nz(values: np.ndarray, axis: str) -> np.ndarray:
    """Load factor (g, positive up) from an accelerometer in g of the declared ``axis``."""
    if axis not in ACCEL_AXES:
        raise DataError(f"--accel-axis: must be one of {', '.join(ACCEL_AXES)}, got {axis!r}")
    values = np.asarray(values, dtype=float)
    return -values if axis == "az" else values


def station_correction(nz: np.ndarray, q_rad_s: np.ndarray, dt: float,
                       station_m: float) -> np.ndarray:
    """``nz`` at the centre of gravity from an accelerometer ``station_m`` ahead of it."""
    qdot = np.gradient(np.asarray(q_rad_s, dtype=float), dt, edge_order=2)
    return np.asarray(nz, dtype=float) - station_m * qdot / G0


def low_frequency_phase_deg(time_s, u, y, band_rad_s, fraction: float = 0.1) -> float | None:
    """Phase (deg, -180..180) of the record's own ``Y/U`` over the lowest ``fraction`` of the
    band: the angle of ``sum Y conj(U)`` over 8 frequencies there (a cross-spectrum
    average, so the best-excited frequencies weigh most). None if the input has no power."""
    t = np.asarray(time_s, dtype=float)
    dt = float(t[1] - t[0])
    lo, hi = float(band_rad_s[0]), float(band_rad_s[1])
    omega = np.linspace(lo, lo + fraction * (hi - lo), 8)
    kernel = np.exp(-1j * np.outer(omega, t))
    uu = dt * kernel @ (np.asarray(u, dtype=float) - np.mean(u))
    yy = dt * kernel @ (np.asarray(y, dtype=float) - np.mean(y))
    cross = complex(np.sum(yy * np.conj(uu)))
    if not np.any(np.abs(uu) > 0) or cross == 0:
        return None
    return math.degrees(math.atan2(cross.imag, cross.real))


def input_sign_warning(phase_deg: float | None, input_scale: float) -> str | None:
    """One line when the low-frequency phase says the input, as scaled, is nose-down positive."""
    if phase_deg is None or abs(phase_deg) <= NOSE_DOWN_PHASE_DEG:
        return None
    return (f"the record's Y/U has phase {phase_deg:.0f} deg at the band's low end: with "
            f"--input-scale {input_scale:g} the input looks nose-down positive (e.g. elevator "
            "trailing edge down positive); a pitch LOES expects nose-up positive: declare it "
            f"with --input-scale {-input_scale:g}")


def form_units(provenance: dict, form_outputs, columns, path) -> list:
    """The unit each output was converted to (None: the file states none and none was given),
    checked against the form's outputs (:func:`unit_kind_problem`); a mismatch is a DataError
    naming the column."""
    chans = (provenance or {}).get("channels", {})
    roles = ["output", *(f"output_{k}" for k in range(2, len(form_outputs) + 1))]
    units = []
    for role, name, column in zip(roles, form_outputs, columns, strict=False):
        target = chans.get(role, {}).get("converted_to")
        problem = unit_kind_problem(name, target, column, path)
        if problem:
            raise DataError(problem)
        units.append(target)
    return units


def describe(record, input_scale: float, accel_axis: str, station_m: float | None,
             airspeed_column: str | None, units: list, band_rad_s) -> tuple[dict, float | None]:
    """The conventions an ``identify`` run used, for its report and JSON, and the mean airspeed
    (m/s) of ``airspeed_column`` (None without one)."""
    y = np.asarray(record.outputs, dtype=float)
    first = y if y.ndim == 1 else y[:, 0]
    phase = (low_frequency_phase_deg(record.time_s, record.inputs, first, band_rad_s)
             if units and units[0] in (None, "rad/s") else None)
    doc = {"input_scale": float(input_scale),
           "input_positive": "nose up expected by the pitch LOES; the recorded input times "
                             f"{input_scale:g}",
           "low_frequency_phase_deg": phase,
           "nose_down_positive_suspected": phase is not None and abs(phase) > NOSE_DOWN_PHASE_DEG,
           "output_units": units,
           "accel_axis": accel_axis if "g" in units or "nz" in record.channels else None,
           "accel_station_m": station_m,
           "accel_station": ("corrected to the c.g." if station_m is not None
                             else "unknown: not corrected" if "g" in units else None)}
    airspeed = None
    if airspeed_column is not None:
        v = np.asarray(record.channels["airspeed"], dtype=float)
        if not (np.all(np.isfinite(v)) and np.all(v > 0)):
            raise DataError(f"{record.source}: --airspeed-column {airspeed_column!r}: the "
                            "airspeed must be finite and > 0 m/s in every sample")
        airspeed = float(np.mean(v))
        doc["airspeed_m_s"] = airspeed
        doc["airspeed_column"] = airspeed_column
        doc["airspeed_range_m_s"] = [float(np.min(v)), float(np.max(v))]
    return doc, airspeed


def warnings(doc: dict) -> list:
    """The conventions' warnings: a reversed input sign (:func:`input_sign_warning`)."""
    line = input_sign_warning(doc.get("low_frequency_phase_deg"), doc["input_scale"])
    return [line] if line else []
