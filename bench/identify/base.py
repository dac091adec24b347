"""What every identifier shares: settings, the estimate object, and the frequency transforms."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from functools import lru_cache

import numpy as np
import scipy.signal

from bench import forms, loes
from bench.checks import BAND, Param
from bench.errors import IdentificationError
from bench.record import Record

__all__ = ["Settings", "Estimate", "czt_transform", "hold_factor", "uniform_grid",
           "require_form", "form_refusal", "END_TERMS", "MIN_POINTS", "MAX_POINTS",
           "MAX_TAU_S", "COMMON_SETTINGS"]

END_TERMS = ("off", "on", "auto")
# limits of the chosen grid and the delay scan: the noise kernel is (2 points)^2 and the scan
# (tau_max / 2.5 ms) x points; beyond these a fit gains nothing and only exhausts memory
MIN_POINTS, MAX_POINTS = 8, 4000
MAX_TAU_S = 2.0

COMMON_SETTINGS = (
    Param("band_rad_s", BAND, (0.1, 10.0), "frequency band of the fit", option="--band"),
    Param("points", int, 200, "points of the uniform grid over the band, where the method "
          "chooses its grid", lo=MIN_POINTS, hi=MAX_POINTS),
    Param("tau_max_s", float, 0.3, "upper bound of the delay (czt-eem-oem: its delay scan and "
          "its fit; time-oe: its fit; fft-ls fits the delay free of it, as the traditional "
          "method does)", lo=0,
          hi=MAX_TAU_S, unit="s", option="--tau-max"),
    Param("form", str, forms.DEFAULT_FORM, "LOES form (bench.forms): which outputs are fitted "
          "and how; an identifier fits the forms it declares (FORMS) and refuses the others",
          choices=forms.NAMES),
)
"""Settings every identifier receives (the documented interface); a method declares its own
besides."""

_COMMON = {p.name: p.default for p in COMMON_SETTINGS}


@dataclass(frozen=True)
class Settings:
    """Identifier settings (scenario ``[identify]``; CLI ``identify`` options).

    ``band_rad_s``, ``points`` and ``tau_max_s`` are :data:`COMMON_SETTINGS`. ``end_terms`` and
    ``max_iter`` are czt-eem-oem's own (declared in its module; fields so that
    ``Settings(end_terms="on")`` reads directly). Any other method's own keys are in
    ``options`` and read as attributes too: ``settings.order``.
    """

    band_rad_s: tuple[float, float] = _COMMON["band_rad_s"]
    points: int = _COMMON["points"]
    tau_max_s: float = _COMMON["tau_max_s"]
    end_terms: str = "off"
    max_iter: int = 60
    form: str = forms.DEFAULT_FORM
    options: tuple = ()

    def __post_init__(self):
        if isinstance(self.options, Mapping):
            object.__setattr__(self, "options", tuple(sorted(self.options.items())))

    def __getattr__(self, name):  # only reached when no field has the name
        for key, value in self.__dict__.get("options", ()):
            if key == name:
                return value
        raise AttributeError(f"Settings has no {name!r} (fields and options: "
                             f"{', '.join(self.as_dict())})")

    def as_dict(self) -> dict:
        """Every field and option by name."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "options"}
        out.update(self.options)
        return out

    @classmethod
    def from_values(cls, values: Mapping) -> Settings:
        """Settings from declared values: the fields by name, the rest as ``options``."""
        own = {f.name for f in fields(cls)} - {"options"}
        return cls(**{k: v for k, v in values.items() if k in own},
                   options={k: v for k, v in values.items() if k not in own})


@dataclass
class Estimate:
    """An identified LOES with its standard errors and how the fit ended."""

    method: str
    theta: np.ndarray
    std_theta: np.ndarray
    cov: np.ndarray
    cost: float
    iterations: int
    converged: bool
    reason: str
    band_rad_s: tuple[float, float]
    extra: dict = field(default_factory=dict)
    form: str = forms.DEFAULT_FORM

    @property
    def params(self) -> dict[str, float]:
        """Parameters and derived quantities of the form by name."""
        return forms.get(self.form).as_dict(self.theta)

    @property
    def std_error(self) -> dict[str, float]:
        """Standard errors of :attr:`params`, the derived ones by the form's propagation."""
        form = forms.get(self.form)
        out = dict(zip(form.params, (float(x) for x in self.std_theta), strict=True))
        out.update(form.derived_std(self.theta, self.cov))
        return out

    def to_control(self, pade=None) -> loes.DelayedTf:
        """The LOES as a python-control transfer function with its delay beside it,
        ``(tf, delay_s)``; with ``pade = N`` the delay's Pade form is in ``tf`` and ``delay_s``
        is 0 (:func:`bench.loes.to_control`)."""
        return loes.to_control(self.theta, pade)

    def to_dict(self) -> dict:
        """The documented ``identify --json`` document (plus extra keys; ``form`` where it is
        not ``q``, whose document stays interface v1's)."""
        head = {} if self.form == forms.DEFAULT_FORM else {"form": self.form}
        return {
            **head,
            "schema_version": 1,
            "method": self.method,
            "band_rad_s": list(self.band_rad_s),
            "converged": bool(self.converged),
            "reason": self.reason,
            "iterations": int(self.iterations),
            "estimate": _finite_or_none(self.params),
            "std_error": _finite_or_none(self.std_error),
            "cost": float(self.cost),
            **{k: v for k, v in self.extra.items() if not isinstance(v, np.ndarray)},
        }


def _finite_or_none(d):
    return {k: (v if math.isfinite(v) else None) for k, v in d.items()}


def form_refusal(form: str, supported, method: str) -> str | None:
    """Why ``method`` (declaring the forms ``supported``) cannot fit ``form``, or None."""
    if form in supported:
        return None
    return (f"method {method!r} fits only the form(s) {', '.join(supported)}, not {form!r}; "
            f"czt-eem-oem fits every form ({', '.join(forms.NAMES)})")


def require_form(record: Record, settings: Settings, supported, method: str) -> None:
    """Refuse (:class:`IdentificationError`, one line) a form the method does not fit, or a
    record whose outputs do not match the form: an identifier never fits another model than
    the one asked for."""
    form = getattr(settings, "form", forms.DEFAULT_FORM)
    problem = (form_refusal(form, supported, method)
               or forms.form_problem(form, record.n_outputs))
    if problem:
        raise IdentificationError(f"{record.source or 'record'}: identify.form: {problem}")


def uniform_grid(band_rad_s, points) -> np.ndarray:
    """``points`` uniformly spaced frequencies spanning ``band_rad_s`` (rad/s)."""
    lo, hi = band_rad_s
    return np.linspace(lo, hi, points)


@lru_cache(maxsize=64)
def _zoom(n, dt, w0, dw, m):
    return scipy.signal.CZT(n, m=m, w=np.exp(-1j * dw * dt), a=np.exp(1j * w0 * dt))


def czt_transform(x: np.ndarray, dt: float, omega_rad_s: np.ndarray) -> np.ndarray:
    """Finite Fourier transform ``dt * sum_n x_n exp(-j omega t_n)`` on a uniform grid.

    Computed with the Chirp-Z transform (seed paper eqs. 7-10); ``t_n = n dt``. A 2-D ``x`` is
    transformed along its last axis (one record per row, one FFT call for all).
    """
    w0 = float(omega_rad_s[0])
    dw = float(omega_rad_s[1] - omega_rad_s[0]) if len(omega_rad_s) > 1 else 0.0
    return dt * _zoom(np.shape(x)[-1], dt, w0, dw, len(omega_rad_s))(x)


def hold_factor(omega_rad_s: np.ndarray, dt: float, hold: str) -> np.ndarray:
    """Transform of the hold between input samples: ``(1 - exp(-j w dt)) / (j w dt)`` for "zoh"."""
    if hold == "none":
        return np.ones(len(omega_rad_s), dtype=complex)
    s_dt = 1j * np.asarray(omega_rad_s) * dt
    return (1.0 - np.exp(-s_dt)) / s_dt


def _trapezoid(x, dt, omega_rad_s):
    """Finite Fourier transform of the samples over ``[t_0, t_{N-1}]`` by the trapezoid rule."""
    late = np.exp(-1j * omega_rad_s * dt * (len(x) - 1))
    return czt_transform(x, dt, omega_rad_s) - 0.5 * dt * (x[0] + x[-1] * late)


def record_transforms(record: Record, omega_rad_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(U, Y) over the record's span ``[0, T]``, ``T = (N - 1) dt``, on ``omega_rad_s``.

    The output samples are samples of a continuous signal (trapezoid rule, so a record that does
    not end at rest has exact boundary terms). A held input covers ``[0, T)`` with its first
    ``N - 1`` samples and the hold's transfer function; an input given as samples of a
    continuous signal is transformed like the output.
    """
    dt = record.dt
    if np.ndim(record.outputs) > 1:  # several outputs: one transform each, shape (k, n)
        y = np.array([_trapezoid(col, dt, omega_rad_s) for col in record.output_columns()])
    else:
        y = _trapezoid(record.outputs, dt, omega_rad_s)
    if record.hold == "zoh":
        u = czt_transform(record.inputs[:-1], dt, omega_rad_s) * hold_factor(
            omega_rad_s, dt, "zoh")
    else:
        u = _trapezoid(record.inputs, dt, omega_rad_s)
    return u, y
