"""Excitation-input design: accuracy predicted from the Fisher information, and the tune search.

Prediction (fast, no noise drawn). For one case, the clean record is identified by czt-eem-oem;
at that noise-free estimate ``theta`` the output-error sensitivities ``S`` give the sandwich
covariance of the identifier (``bench.identify.czt_eem_oem``)::

    cov = sigma^2 dt^2 A^-1 S^T K S A^-1,   A = S^T S,
    sigma = hypot(noise.level x RMS(clean output), noise.std)   (as bench.study.prepare)

with ``K`` the correlation of white noise's transforms on the grid. The noise variance is known
here, not estimated. zeta and omega follow by first-order propagation
(:func:`bench.identify.loes.derived_std`). The noise-free estimate minus the truth is the bias
of the approximation (a LOES fitted with the input's spectrum as weight), so the predicted error
of a quantity is ``sqrt(bias^2 + std^2)``. Only white output noise is modelled (input noise,
Gauss-Markov colour, turbulence and a pilot are ignored), and the prediction is czt-eem-oem's
whatever ``identify.method`` says; the Monte Carlo check runs the case's own method.

Objectives (smaller is better):

``relative-error``
    ``sum_k w_k e_k / |x_k| / sum_k w_k`` over zeta, omega_rad_s and tau_s, ``e_k`` the predicted
    error ``sqrt(bias^2 + std^2)`` (or the Monte Carlo RMSE), ``x_k`` the truth; the delay's scale
    is at least ``TAU_SCALE_S`` so a near-zero true delay does not dominate. Weights are 1 unless
    given as ``relative-error:zeta=2,omega=1,tau=1``. Split (:func:`error_split`) into a bias
    part and a variance part that add up to it: each ``e_k`` apportioned by ``bias^2 / e_k^2``
    and ``std^2 / e_k^2`` (the mean-square-error decomposition).
``relative-std``
    The same with the standard errors alone (Monte Carlo: the std): the classical input-design
    criterion, information only, blind to the bias of the approximation.
``level-probability``
    ``1 - P(identified MIL-STD-1797A Level = true Level)``: predicted from ``LEVEL_DRAWS`` draws
    of a normal distribution (the estimate and its covariance, fixed seed), or the fraction of
    Monte Carlo runs. Ties are broken by the relative error.

Conditions of the comparison (a flight test by default).

Noise, ``noise_model``: ``"absolute"`` (default) holds the sensor noise fixed in output units for
every candidate, at the scenario input's own noise std ``sigma`` above (``[noise] std`` when the
scenario gives only that; ``level`` x RMS of the clean output of the scenario's own input when it
gives only a level); ``"relative"`` is the bench's (std = level x RMS of each candidate's own
clean output, so an input's size cancels on a linear plant).

Amplitude, ``scaling``: ``"limits"`` (default) scales each candidate to the largest amplitude
its excursion limits allow (:data:`LIMITS`: stick = peak input, q = peak output, theta = peak
pitch-attitude change, alpha, nz); the smallest ratio limit / excursion is the binding limit.
Default limits are the peaks of the scenario's own input's response, so that input is feasible
at its own amplitude (factor 1, every limit binding at once). theta is the integral of q over
the record (trapezoid rule; theta' = q wings level, Stevens & Lewis, *Aircraft Control and
Simulation*, 2nd ed., eq. 1.4-3), for every plant kind. alpha and nz are the plant kind's declared
``CHANNELS`` (``bench.plants``: JSBSim always, an FMU when its ``channels`` list them), as
excursions from their first sample (the trim); a plant without them (tf) is limited by stick, q
and theta only. On a nonlinear plant the scaling is repeated (at most ``SCALE_ITERATIONS``
times) until every excursion is within ``LIMIT_RTOL`` of its limit. ``"energy"`` scales each
candidate so that its input RMS over the record equals the scenario input's (equal input energy);
``"none"`` flies each candidate at its own amplitude. Under these two, only limits given
explicitly apply, as constraints.

The search (:func:`tune`) builds every candidate through :func:`bench.scenario.loads`, so a
candidate obeys every rule a scenario file does. The scenario's ``[matrix]`` is set aside: the
design point is the base case (its ``[noise]`` and ``[identify]`` tables). Constraints: record
duration (the time on condition), the excursion limits (under ``"energy"``/``"none"``), and the
fraction of samples on an actuator limit where the plant reports one (``Simulation.info`` keys
holding ``limit`` and ``fraction``: JSBSim's ``rate_limit_fraction``,
``position_limit_fraction``, the FMU's ``fraction_on_rate_limit``...; a plant that reports none
cannot violate it).

What it finds on the shipped scenarios, and the command that regenerates ``reports/tune/``, is
in the README ("Choosing the input before flight test").
"""

from __future__ import annotations

import copy
import itertools
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tomli_w

from bench import forms, loes, plants
from bench import scenario as scenario_mod
from bench.errors import BenchError, ScenarioError
from bench.identify import czt_eem_oem
from bench.identify.base import record_transforms, uniform_grid
from bench.inputs import RULES_OF_THUMB, relative_peak_factor, rule_of_thumb_pulse_s
from bench.noise import noise_std as _noise_std
from bench.record import Record
from bench.report.labels import QUANTITIES
from bench.rest import end_of_record
from bench.score import fq
from bench.score.level_uncertainty import level_probabilities
from bench.score.n_alpha import flight_condition_doc
from bench.score.stats import case_stats
from bench.study.harness import run_chunk
from bench.study.prepare import prepare

__all__ = ["Prediction", "predict", "parse_vary", "parse_objective", "tune", "format_table",
           "write_tuned_scenario", "limit_fraction", "relative_error", "OBJECTIVES",
           "NOISE_MODELS", "SCALINGS", "LIMITS", "MAX_CANDIDATES", "TAU_SCALE_S",
           "LEVEL_DRAWS", "excursions", "error_split", "noise_std"]

OBJECTIVES = ("relative-error", "relative-std", "level-probability")
NOISE_MODELS = ("absolute", "relative")
SCALINGS = ("limits", "energy", "none")
LIMITS = {  # excursion limit -> (tune option, unit)
    "stick": ("--max-amplitude", "input units (peak |input|)"),
    "q": ("--max-q", "output units (peak |q|; rad/s for the shipped plants)"),
    "theta": ("--max-theta", "output units x s (peak |integral of q dt|; rad for q in rad/s)"),
    "alpha": ("--max-alpha", "rad (peak |alpha - alpha(0)|)"),
    "nz": ("--max-nz", "g (peak |nz - nz(0)|)"),
}
SCALE_ITERATIONS = 5
LIMIT_RTOL = 1e-6
MAX_CANDIDATES = 500
TAU_SCALE_S = 0.02
LEVEL_DRAWS = 2000
ERROR_KEYS = forms.get(forms.DEFAULT_FORM).headline_names  # the q form's objective, by default
_WEIGHT_NAMES = {"zeta": "zeta", "omega": "omega_rad_s", "omega_rad_s": "omega_rad_s",
                 "tau": "tau_s", "tau_s": "tau_s"}
_TABLES = ("plant", "input", "record", "noise", "identify", "truth")


# --- prediction ------------------------------------------------------------------------------

@dataclass
class Prediction:
    """Predicted accuracy of czt-eem-oem on one case, and what the constraints look at."""

    theta: np.ndarray            # noise-free estimate (the form's parameters)
    cov: np.ndarray              # predicted covariance of theta
    std: dict                    # every parameter and derived quantity of the form
    bias: dict                   # noise-free estimate minus truth
    truth: dict                  # the case's truth (prepare), derived quantities included
    noise_std: float
    output_rms: float
    input_peak: float
    input_rms: float
    relative_peak_factor: float
    limit_fraction: float | None
    excursions: dict = field(default_factory=dict)   # LIMITS name -> peak excursion
    form: str = forms.DEFAULT_FORM
    rest_at_end: dict = field(default_factory=dict)  # bench.rest.end_of_record of the record
    fit_reason: str = ""           # the noise-free fit's own reason (converged or not)

    def error(self, key) -> float:
        return math.hypot(self.bias[key], self.std[key])

    def to_dict(self) -> dict:
        return {"std": dict(self.std), "bias": dict(self.bias),
                "estimate_noise_free": dict(zip(forms.get(self.form).params,
                                                map(float, self.theta), strict=True)),
                "noise_std": self.noise_std, "output_rms": self.output_rms,
                "excursions": dict(self.excursions), "rest_at_end": dict(self.rest_at_end)}


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def limit_fraction(info: dict) -> float | None:
    """Largest fraction of samples on an actuator limit in ``Simulation.info``, None if none."""
    values = [float(v) for k, v in info.items()
              if "limit" in k and "fraction" in k and isinstance(v, int | float)
              and math.isfinite(v)]
    return max(values) if values else None


def noise_std(case, clean_outputs) -> float:
    """The output noise std of ``case`` on its clean output (``bench.noise.noise_std``)."""
    return _noise_std(case.noise["level"], case.noise.get("std", 0.0), clean_outputs)


def excursions(clean, dt: float, channels: dict) -> dict:
    """Peak excursions of one clean response, by :data:`LIMITS` name (module docstring).

    ``channels`` maps the roles ``alpha`` and ``nz`` to channel names (a plant kind's
    ``CHANNELS``); a role whose channel the record lacks is left out.
    """
    q = np.asarray(clean.outputs, dtype=float)
    theta = np.concatenate([[0.0], np.cumsum(0.5 * (q[1:] + q[:-1]))]) * dt
    out = {"stick": float(np.max(np.abs(clean.inputs))), "q": float(np.max(np.abs(q))),
           "theta": float(np.max(np.abs(theta)))}
    for role in ("alpha", "nz"):
        name = channels.get(role)
        if name in clean.channels:
            x = np.asarray(clean.channels[name], dtype=float)
            out[role] = float(np.max(np.abs(x - x[0])))
    return out


def predict(case, base_dir: Path, prep=None) -> Prediction:
    """Predicted standard errors and bias of czt-eem-oem for ``case`` (module docstring).

    The noise std is :func:`noise_std` of the clean output; ``prep`` is the case's
    :func:`bench.study.prepare.prepare` if already at hand.

    Examples
    --------
    >>> from bench import scenario
    >>> sc = scenario.load("scenarios/f14_3211.toml")   # doctest: +SKIP
    >>> predict(sc.cases[2], sc.base_dir).std["zeta"]    # doctest: +SKIP
    0.0089
    """
    prep = prep or prepare(case, base_dir)
    clean = prep.clean
    record = Record(prep.time_s, clean.inputs, clean.outputs, clean.hold)
    settings = case.settings
    omega = uniform_grid(settings.band_rad_s, settings.points)
    est = czt_eem_oem.identify(record, settings)
    u, _ = record_transforms(record, omega)
    kernel = czt_eem_oem.noise_kernel(len(record.outputs), record.dt, omega)
    sigma = noise_std(case, clean.outputs)
    form = forms.get(est.form)
    theta, cov, std = (_q_covariance(est, record, omega, u, kernel, sigma)
                       if settings.form == forms.DEFAULT_FORM and record.n_outputs == 1 else
                       _form_covariance(form, est, omega, u, kernel, sigma, record.dt))
    truth = prep.truth.to_dict()
    params = est.params
    bias = {k: params[k] - truth[k] for k in form.scored_names}
    return Prediction(theta=theta, cov=cov, std=std, bias=bias, truth=truth, form=form.name,
                      noise_std=sigma, output_rms=_rms(clean.outputs),
                      input_peak=float(np.max(np.abs(clean.inputs))),
                      input_rms=_rms(clean.inputs),
                      relative_peak_factor=_active_rpf(clean.inputs),
                      limit_fraction=limit_fraction(clean.info),
                      excursions=excursions(clean, record.dt,
                                            plants.kind(case.plant["kind"]).channels),
                      rest_at_end=end_of_record(prep.time_s, clean.outputs,
                                                settings.band_rad_s[0]),
                      fit_reason=("" if est.converged else f"not converged: {est.reason}"))


def _q_covariance(est, record, omega, u, kernel, sigma):
    """The q form's predicted covariance: czt-eem-oem's own model (its end terms included)."""
    theta = np.asarray(est.theta, dtype=float)
    t_end = None
    if est.extra.get("end_terms"):
        t_end = record.dt * (len(record.time_s) - 1)
        theta = np.concatenate([theta, est.extra["end_term_values"]])
    _, jac = czt_eem_oem._model(theta, omega, u, t_end)
    jr = np.concatenate([jac.real, jac.imag], axis=0)
    a_inv = np.linalg.pinv(jr.T @ jr)
    cov = (sigma * record.dt) ** 2 * a_inv @ (jr.T @ kernel @ jr) @ a_inv
    cov5 = cov[:5, :5]
    std = loes.derived_std(theta[:5], cov5)
    std["tau_s"] = float(np.sqrt(max(cov5[4, 4], 0.0)))
    return theta[:5], cov5, std


def _form_covariance(form, est, omega, u, kernel, sigma, dt):
    """Any single-output form's predicted covariance: the output error's sandwich
    ``(sigma dt)^2 A^-1 J^T K J A^-1`` with ``J = dG/dtheta U`` at the noise-free fit."""
    theta = np.asarray(est.theta, dtype=float)
    if form.n_outputs != 1:
        raise ScenarioError(f"tune: form {form.name!r} has {form.n_outputs} outputs; the "
                            "prediction is for single-output forms")
    _, dg = form.sensitivities(theta, omega)
    jac = dg[0] * u[:, None]
    jr = np.concatenate([jac.real, jac.imag], axis=0)
    a_inv = np.linalg.pinv(jr.T @ jr)
    cov = (sigma * dt) ** 2 * a_inv @ (jr.T @ kernel @ jr) @ a_inv
    std = dict(zip(form.params, (float(x) for x in np.sqrt(np.clip(np.diag(cov), 0, None))),
                   strict=True))
    std.update(form.derived_std(theta, cov))
    return theta, cov, std


def _active_rpf(u) -> float:
    """Relative peak factor over the part of the record where the input is not at rest."""
    on = np.flatnonzero(np.abs(u) > 0)
    return relative_peak_factor(u[on[0]:on[-1] + 1]) if len(on) else float("nan")


# --- objectives ------------------------------------------------------------------------------

def parse_objective(text: str, keys=ERROR_KEYS) -> tuple[str, dict]:
    """``"relative-error[:zeta=W,omega=W,tau=W]"`` or ``"level-probability"`` -> (name, weights).

    ``keys`` are the quantities of the objective: the form's headline ones (the q form's zeta,
    omega, tau by default); a weight names one of them (the q form's also by its short name)."""
    name, _, rest = text.partition(":")
    if name not in OBJECTIVES:
        raise ScenarioError(f"--objective {text!r}: must be one of {', '.join(OBJECTIVES)}")
    weights = dict.fromkeys(keys, 1.0)
    names = {**{k: k for k in keys}, **{a: k for a, k in _WEIGHT_NAMES.items() if k in keys}}
    for item in filter(None, rest.split(",")):
        key, _, value = item.partition("=")
        if key.strip() not in names:
            raise ScenarioError(f"--objective {text!r}: weight {key!r} must be one of "
                                f"{', '.join(dict.fromkeys(names))}")
        try:
            weights[names[key.strip()]] = float(value)
        except ValueError:
            raise ScenarioError(f"--objective {text!r}: weight {key!r} must be a number, "
                                f"got {value!r}") from None
    if any(w < 0 for w in weights.values()) or sum(weights.values()) <= 0:
        raise ScenarioError(f"--objective {text!r}: weights must be >= 0 and not all 0")
    return name, weights


def _scale(key, truth) -> float:
    x = abs(truth[key])
    return max(x, TAU_SCALE_S) if key.startswith("tau_") else x  # a delay may be 0


def relative_error(errors: dict, truth: dict, weights: dict) -> float:
    """Weighted mean of ``errors[k] / |truth[k]|`` (module docstring)."""
    total = sum(weights.values())
    return sum(w * errors[k] / _scale(k, truth) for k, w in weights.items()) / total


def error_split(bias: dict, std: dict, truth: dict, weights: dict) -> dict | None:
    """The relative error of ``hypot(bias, std)`` split into its bias and variance parts, which
    add up to it (module docstring); None where a bias or std is not finite."""
    if not all(math.isfinite(x[k]) for x in (bias, std) for k in weights):
        return None
    parts = {"bias": {}, "variance": {}}
    for k in weights:
        b2, s2 = bias[k] ** 2, std[k] ** 2
        e = math.sqrt(b2 + s2)
        parts["bias"][k] = b2 / e if e > 0 else 0.0
        parts["variance"][k] = s2 / e if e > 0 else 0.0
    return {name: relative_error(errs, truth, weights) for name, errs in parts.items()}


def level_of(values: dict, fc: dict | None) -> int | None:
    """MIL-STD-1797A Level of zeta, omega_rad_s, tau_s, inv_t_theta2_rad_s under the flight
    condition ``fc`` (:func:`bench.score.n_alpha.flight_condition_doc`: n/alpha from the
    plant's steady state where it has one, as in studies); None if no finite estimate."""
    if fc is None or fc.get("category") is None:
        raise ScenarioError("level-probability: the plant's flight_condition.category must be "
                            "given (A, B or C; no default)")
    if fc.get("n_alpha_g_per_rad") is None and not fc.get("airspeed_m_s"):
        raise ScenarioError("level-probability: the plant's flight_condition needs "
                            "n_alpha_g_per_rad or airspeed_m_s")
    return fq.judge({**values, "tau_s": max(values["tau_s"], 0.0)}, fc)["level"]


def _predicted_level_probability(pred: Prediction, fc) -> float:
    true_level = level_of(pred.truth, fc)
    result = level_probabilities(pred.theta, pred.cov, fc, draws=LEVEL_DRAWS, seed=0)
    return result["probabilities"]["overall"].get(str(true_level), 0.0)


def _mc_level_probability(runs, truth, fc) -> float:
    true_level = level_of(truth, fc)
    ok = [r for r in runs if r["converged"]]
    hits = sum(level_of(r["estimate"], fc) == true_level for r in ok
               if all(r["estimate"].get(k) is not None
                      for k in forms.get(forms.DEFAULT_FORM).scored_names))
    return hits / len(runs) if runs else float("nan")


# --- --vary ----------------------------------------------------------------------------------

def _key_types(key: str):
    return scenario_mod.key_types(key)


def parse_vary(spec: str) -> tuple[str, list]:
    """``"TABLE.KEY=LO:HI:STEP"`` (or ``"TABLE.KEY=V1,V2,..."``) -> (key, values).

    ``LO:HI:STEP`` gives ``LO, LO + STEP, ...`` up to ``HI`` inclusive (to 1e-9 of a step).
    Raises :class:`~bench.errors.ScenarioError` naming the spec and the rule it breaks.

    Examples
    --------
    >>> parse_vary("input.pulse_s=1.0:2.0:0.5")
    ('input.pulse_s', [1.0, 1.5, 2.0])
    """
    where = f"--vary {spec!r}"
    key, sep, rhs = spec.partition("=")
    key = key.strip()
    if not sep or not rhs.strip():
        raise ScenarioError(f"{where}: must be KEY=LO:HI:STEP (or KEY=V1,V2,...)")
    problems = scenario_mod._dotted_problems(where, "", key)
    if problems:
        raise ScenarioError(problems[0])
    types = _key_types(key)
    if ":" in rhs and types is str:
        raise ScenarioError(f"{where}: {key} takes text values (KEY=V1,V2,...), not a range")
    if ":" in rhs:
        values = _range_values(where, rhs)
    elif types is str:
        values = [v.strip().strip("'\"") for v in rhs.split(",")]
    else:
        values = [_scalar(v.strip()) for v in rhs.split(",")]
    if len(values) > MAX_CANDIDATES:
        raise ScenarioError(f"{where}: {len(values)} values; at most {MAX_CANDIDATES}")
    if types is int:
        if not all(isinstance(v, int | float) and float(v).is_integer() for v in values):
            raise ScenarioError(f"{where}: {key} takes integers, got {values!r}")
        values = [int(v) for v in values]
    return key, values


def _scalar(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text.strip("'\"")


def _range_values(where, rhs) -> list[float]:
    parts = rhs.split(":")
    if len(parts) != 3:
        raise ScenarioError(f"{where}: a range is LO:HI:STEP, three numbers")
    try:
        lo, hi, step = (float(p) for p in parts)
    except ValueError:
        raise ScenarioError(f"{where}: LO, HI and STEP must be numbers") from None
    if not all(math.isfinite(x) for x in (lo, hi, step)):
        raise ScenarioError(f"{where}: LO, HI and STEP must be finite")
    if step <= 0:
        raise ScenarioError(f"{where}: STEP must be positive, got {step:g}")
    if lo > hi:
        raise ScenarioError(f"{where}: LO must not exceed HI, got {lo:g} > {hi:g}")
    n = math.floor((hi - lo) / step + 1e-9) + 1
    if n > MAX_CANDIDATES:
        raise ScenarioError(f"{where}: {n} values; at most {MAX_CANDIDATES} (use a larger STEP)")
    return [round(lo + i * step, 10) for i in range(n)]


# --- the search ------------------------------------------------------------------------------

@dataclass
class _Candidate:
    params: dict
    adjusted: dict = field(default_factory=dict)   # set by the conditions, not by --vary
    case: object = None
    prep: object = None
    prediction: Prediction | None = None
    violations: list = field(default_factory=list)
    error: str | None = None
    predicted: float = math.nan
    predicted_rel: float = math.nan
    split: dict | None = None                       # bias / variance parts of predicted_rel
    binding: str | None = None                      # the limit that sets the amplitude
    mc: dict | None = None

    @property
    def feasible(self) -> bool:
        return self.error is None and not self.violations


def _variant_raw(raw: dict, params: dict) -> dict:
    variant = copy.deepcopy(raw)
    variant.pop("matrix", None)
    for key, value in params.items():
        scenario_mod._set_dotted(variant, key, value)
    return variant


def _build(sc, params, adjusted=None) -> _Candidate:
    cand = _Candidate(params=params, adjusted=dict(adjusted or {}))
    try:
        text = tomli_w.dumps(_variant_raw(sc.raw, {**params, **cand.adjusted}))
        cand.case = scenario_mod.loads(text, sc.path).cases[0]
        cand.prep = prepare(cand.case, sc.base_dir)
        cand.prediction = predict(cand.case, sc.base_dir, cand.prep)
    except ScenarioError as exc:
        cand.error = str(exc).splitlines()[0].removeprefix(f"{sc.path}: ")
    except (BenchError, np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:
        cand.error = f"{type(exc).__name__}: {exc}"
    return cand


def _ratios(pred: Prediction, limits: dict) -> dict:
    """limit / excursion for every limit whose excursion is not zero."""
    return {ch: lim["value"] / pred.excursions[ch] for ch, lim in limits.items()
            if pred.excursions.get(ch, 0.0) > 0}


def _binding(ratios: dict) -> str | None:
    """The limit(s) with the smallest ratio, ties (within LIMIT_RTOL) joined by '+'."""
    if not ratios:
        return None
    low = min(ratios.values())
    return "+".join(ch for ch, r in ratios.items() if r <= low * (1 + LIMIT_RTOL))


def _conditioned(sc, params, base: _Candidate, noise_model, scaling, limits) -> _Candidate:
    """The candidate ``params`` under the comparison's conditions (module docstring)."""
    cand = _build(sc, params)
    if cand.prediction is None:
        return cand
    adjusted = {}
    if noise_model == "absolute":   # sensor noise fixed in output units, the base's
        adjusted.update({"noise.level": 0.0, "noise.std": base.prediction.noise_std})
    amplitude = float(cand.case.input["amplitude"])
    if scaling == "energy":
        if cand.prediction.input_rms <= 0:
            cand.error = "the input is zero over the whole record"
            return cand
        ratio = base.prediction.input_rms / cand.prediction.input_rms
        adjusted["input.amplitude"] = float(f"{amplitude * ratio:.6g}")  # a readable number
    if scaling != "limits":
        return _build(sc, params, adjusted) if adjusted else cand
    for _ in range(SCALE_ITERATIONS):
        ratios = _ratios(cand.prediction, limits)
        if not ratios:
            cand.error = "no limited excursion: the response is zero over the whole record"
            return cand
        factor = min(ratios.values())
        if "input.amplitude" in adjusted and abs(factor - 1.0) <= LIMIT_RTOL:
            break
        amplitude *= factor
        adjusted["input.amplitude"] = float(f"{amplitude:.7g}")
        cand = _build(sc, params, adjusted)
        if cand.prediction is None:
            return cand
    cand.binding = _binding(_ratios(cand.prediction, limits))
    return cand


def _violations(cand, constraints, limits) -> list[str]:
    pred, out = cand.prediction, []
    duration = float(cand.case.record["duration_s"])
    if constraints["max_duration_s"] is not None and (
            duration > constraints["max_duration_s"] + 1e-9):
        out.append(f"record.duration_s {duration:g} > {constraints['max_duration_s']:g} s")
    for ch, lim in limits.items():
        x = pred.excursions.get(ch)
        if x is not None and x > lim["value"] * (1 + LIMIT_RTOL):
            what = "peak input" if ch == "stick" else f"peak {ch} excursion"
            out.append(f"{what} {x:.4g} > {lim['value']:.4g}")
    frac = constraints["max_limit_fraction"]
    if frac is not None and pred.limit_fraction is not None and pred.limit_fraction > frac:
        out.append(f"{pred.limit_fraction:.3f} of samples on an actuator limit > {frac:g}")
    return out


def _predicted_objective(cand, name, weights):
    pred = cand.prediction
    if name == "relative-std":
        errors = {k: pred.std[k] for k in weights}
    else:
        errors = {k: pred.error(k) for k in weights}
    rel = relative_error(errors, pred.truth, weights)
    if name == "level-probability":
        fc = flight_condition_doc(cand.prep.plant)
        return 1.0 - _predicted_level_probability(pred, fc), rel
    return rel, rel


def _monte_carlo(sc, cand, seeds, name, weights) -> dict:
    runs = [r.to_row() for r in run_chunk(cand.prep, sc.seed, list(range(seeds)))]
    truth = cand.prediction.truth
    stats = case_stats(runs, truth)
    which = "std" if name == "relative-std" else "rmse"
    errors = {k: stats[k][which] if stats[k][which] is not None else math.inf
              for k in weights}
    rel = relative_error(errors, truth, weights)
    level_p = None
    if name == "level-probability":
        level_p = _mc_level_probability(runs, truth, flight_condition_doc(cand.prep.plant))
    split = None
    if all(stats[k]["bias"] is not None and stats[k]["std"] is not None for k in weights):
        split = error_split({k: stats[k]["bias"] for k in weights},
                            {k: stats[k]["std"] for k in weights}, truth, weights)
    return {"objective": 1.0 - level_p if level_p is not None else rel, "relative_error": rel,
            "relative_error_split": split,
            "level_probability": level_p, "runs": len(runs),
            "converged": sum(r["converged"] for r in runs),
            "method": cand.case.identify["method"],
            "stats": {k: {s: stats[k].get(s) for s in ("mean", "std", "bias", "rmse", "n")}
                      for k in weights}}


def _rank_key(c: _Candidate):
    obj = c.mc["objective"] if c.mc else c.predicted
    tie = c.mc["relative_error"] if c.mc else c.predicted_rel
    return (not c.feasible, c.mc is None, _nan_last(obj), _nan_last(tie))


def _nan_last(x):
    return x if x is not None and math.isfinite(x) else math.inf


def _grid(specs) -> list[dict]:
    keys = [k for k, _ in specs]
    if len(set(keys)) != len(keys):
        dup = next(k for k in keys if keys.count(k) > 1)
        raise ScenarioError(f"--vary {dup}: given more than once")
    n = math.prod(len(v) for _, v in specs)
    if n > MAX_CANDIDATES:
        raise ScenarioError(f"--vary: {n} candidates in all; at most {MAX_CANDIDATES} "
                            "(fewer keys or larger steps)")
    return [dict(zip(keys, combo, strict=True))
            for combo in itertools.product(*(v for _, v in specs))]


def _check_options(vary, mc_seeds, top, noise_model, scaling, given):
    if not vary:
        raise ScenarioError("--vary: give at least one KEY=LO:HI:STEP")
    for option, value in (("--mc-seeds", mc_seeds), ("--top", top)):
        if value < 0:
            raise ScenarioError(f"{option}: must be >= 0, got {value}")
    if noise_model not in NOISE_MODELS:
        raise ScenarioError(f"noise_model: must be one of {', '.join(NOISE_MODELS)}, "
                            f"got {noise_model!r}")
    if scaling not in SCALINGS:
        raise ScenarioError(f"--scaling: must be one of {', '.join(SCALINGS)}, got {scaling!r}")
    for ch, value in given.items():
        if value is not None and not (isinstance(value, int | float) and math.isfinite(value)
                                      and value > 0):
            raise ScenarioError(f"{LIMITS[ch][0]}: must be a positive number, got {value}")
    if scaling != "none" and any(v.partition("=")[0].strip() == "input.amplitude"
                                 for v in vary):
        raise ScenarioError(f"--vary input.amplitude: cannot be varied when amplitudes are "
                            f"scaled (--scaling {scaling}); give --scaling none")


def _resolve_limits(sc, base: _Candidate, scaling: str, given: dict) -> dict:
    """Limit name -> {value, unit, source}: the given ones, and under ``"limits"`` the base
    input's own peaks for the rest (module docstring)."""
    exc = base.prediction.excursions
    kind = sc.cases[0].plant.get("kind")
    for ch, value in given.items():
        if value is not None and ch not in exc:
            known = ", ".join(LIMITS[c][0] for c in LIMITS if c in exc)
            raise ScenarioError(f"{LIMITS[ch][0]}: the {kind} plant of {sc.path} records no "
                                f"{ch} (its limits: {known})")
    out = {}
    for ch, (option, unit) in LIMITS.items():
        if given.get(ch) is not None:
            out[ch] = {"value": float(given[ch]), "unit": unit, "source": option}
        elif scaling == "limits" and exc.get(ch, 0.0) > 0:
            out[ch] = {"value": exc[ch], "unit": unit, "source": "scenario input's response"}
    return out


def tune(scenario_path, vary: list[str], objective: str = "relative-error",
         max_duration_s=None, max_amplitude=None, max_limit_fraction=None, mc_seeds: int = 50,
         top: int = 3, out_dir: Path = Path("results/tune"), noise_model: str = "absolute",
         equal_energy: bool = False, log=None, scaling: str | None = None, max_q=None,
         max_theta=None, max_alpha=None, max_nz=None) -> dict:
    """Search the grid of ``vary`` for the input that minimises ``objective`` (module docstring).

    ``scaling`` defaults to ``"limits"`` (``"energy"`` if ``equal_energy``); ``max_*`` are the
    excursion limits (:data:`LIMITS`; ``max_amplitude`` the stick's). Every candidate is scored
    by the prediction; the ``top`` best feasible ones are then run ``mc_seeds`` Monte Carlo times
    (seeds as ``loes-bench run``) and ranked by the Monte Carlo objective (checked candidates
    first, then the others by their prediction; infeasible last). Writes ``tune.png``
    (objective over the varied keys), ``tune.md`` (the table) and ``<scenario stem>_tuned.toml``
    (the best input, ready for ``loes-bench run``) to ``out_dir``.

    Returns
    -------
    dict
        The documented ``tune --json`` document; ``best`` is ``None`` when no candidate is feasible.
    """
    if scaling is None:
        scaling = "energy" if equal_energy else "limits"
    elif equal_energy and scaling != "energy":
        raise ScenarioError(f"--equal-energy: contradicts --scaling {scaling}")
    given = {"stick": max_amplitude, "q": max_q, "theta": max_theta, "alpha": max_alpha,
             "nz": max_nz}
    _check_options(vary, mc_seeds, top, noise_model, scaling, given)
    sc = scenario_mod.load(scenario_path)
    form = forms.get(sc.cases[0].identify.get("form", forms.DEFAULT_FORM))
    name, weights = parse_objective(objective, form.headline_names)
    grid = _grid([parse_vary(v) for v in vary])
    base = _build(sc, {})
    if base.prediction is None:
        raise ScenarioError(f"{sc.path}: the scenario's own input cannot be simulated and "
                            f"identified ({base.error})")
    if max_limit_fraction is not None and base.prediction.limit_fraction is None:
        raise ScenarioError(f"--max-limit-fraction: the {sc.cases[0].plant.get('kind')} plant of "
                            f"{sc.path} reports no actuator limits, so the constraint cannot "
                            "be checked")
    limits = _resolve_limits(sc, base, scaling, given)
    candidates = [_conditioned(sc, params, base, noise_model, scaling, limits)
                  for params in grid]
    constraints = {"max_duration_s": max_duration_s, "max_amplitude": max_amplitude,
                   "max_limit_fraction": max_limit_fraction}
    for c in candidates:
        if c.prediction is not None:
            c.violations = _violations(c, constraints, limits)
            c.predicted, c.predicted_rel = _predicted_objective(c, name, weights)
            if not math.isfinite(c.predicted):  # no prediction: not a feasible candidate
                bad = [k for k in ERROR_KEYS if not math.isfinite(c.prediction.error(k))]
                c.error = ("no predicted objective: the noise-free fit gives no finite "
                           f"{', '.join(bad) or 'objective'}"
                           + (f" ({c.prediction.fit_reason})" if c.prediction.fit_reason
                              else ""))
            c.split = error_split(c.prediction.bias, c.prediction.std, c.prediction.truth,
                                  weights)
    candidates.sort(key=_rank_key)
    if mc_seeds > 0:
        for c in [c for c in candidates if c.feasible][:top]:
            if log:
                log(f"tune: Monte Carlo x {mc_seeds} of {_label(c.params)}")
            c.mc = _monte_carlo(sc, c, mc_seeds, name, weights)
        candidates.sort(key=_rank_key)
    best = candidates[0] if candidates and candidates[0].feasible else None
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    doc = _document(sc, objective, weights, candidates, best, constraints, mc_seeds)
    base_noise = base.case.noise
    doc["conditions"] = {
        "noise_model": noise_model, "equal_energy": scaling == "energy", "scaling": scaling,
        "input_rms": base.prediction.input_rms, "noise_std": base.prediction.noise_std,
        "noise": _noise_condition(noise_model, base_noise, base.prediction.noise_std),
        "limits": limits,
        "theta": "integral of q over the record (trapezoid rule), every plant kind",
        "scenario_input_excursions": dict(base.prediction.excursions)}
    doc["outputs"] = {"plot": [str(p) for p in _plot(doc, out_dir)]}
    table = out_dir / "tune.md"
    table.write_text(format_table(doc, rows=len(doc["candidates"]), markdown=True) + "\n")
    doc["outputs"]["table"] = str(table)
    if best is not None:
        doc["outputs"]["scenario"] = str(write_tuned_scenario(
            sc, {**best.params, **{k: v for k, v in best.adjusted.items()
                                   if k.startswith("input.")}}, doc, out_dir))
    return doc


def _noise_condition(noise_model, noise: dict, sigma: float) -> dict:
    if noise_model == "relative":
        return {"mode": "relative", "level": float(noise["level"]),
                "std": float(noise.get("std", 0.0)),
                "rule": "std = hypot(level x RMS of each candidate's own clean output, std)"}
    return {"mode": "absolute", "std": sigma, "unit": "output units (as q)",
            "source": ("hypot(noise.level x RMS of the clean output of the scenario's own "
                       f"input, noise.std) with level {float(noise['level']):g}, "
                       f"std {float(noise.get('std', 0.0)):g}; fixed for every candidate")}


def _label(params) -> str:
    return ", ".join(f"{k}={v}" for k, v in params.items())


def _mode_frequency(truth: dict) -> float | None:
    """The frequency the input's rule of thumb is written for: the short period's (q forms),
    the Dutch roll's, or the roll mode's 1/T_R, whichever the truth's form has."""
    for key in ("omega_rad_s", "omega_d_rad_s"):
        if truth.get(key):
            return float(truth[key])
    return 1.0 / truth["t_r_s"] if truth.get("t_r_s") else None


def _rule_of_thumb(sc, candidates) -> dict | None:
    kind = sc.raw.get("input", {}).get("kind")
    truth = next((c.prediction.truth for c in candidates if c.prediction), None)
    omega = _mode_frequency(truth) if truth is not None else None
    if kind not in RULES_OF_THUMB or omega is None:
        return None
    return {"input.kind": kind, "omega_rad_s": omega,
            "input.pulse_s": rule_of_thumb_pulse_s(kind, omega),
            "rule": f"pulse_s = {RULES_OF_THUMB[kind]} / omega (bench.inputs)"}


def _candidate_doc(c: _Candidate) -> dict:
    pred = c.prediction
    obj = c.mc["objective"] if c.mc else c.predicted
    doc = {"params": c.params, "objective": None if not math.isfinite(obj) else obj,
           "objective_source": "monte-carlo" if c.mc else "predicted",
           "objective_predicted": c.predicted if math.isfinite(c.predicted) else None,
           "feasible": c.feasible, "violations": c.violations, "error": c.error,
           "adjusted": c.adjusted, "binding_limit": c.binding}
    if pred is not None:
        doc.update({
            "predicted": pred.to_dict() | {"relative_error": c.predicted_rel,
                                           "relative_error_split": c.split},
            "input": {"peak": pred.input_peak, "rms": pred.input_rms,
                      "amplitude": float(c.case.input["amplitude"]),
                      "relative_peak_factor": pred.relative_peak_factor,
                      "end_s": scenario_mod._input_end_s(c.case.input)},
            "duration_s": float(c.case.record["duration_s"]),
            "limit_fraction": pred.limit_fraction})
    doc["monte_carlo"] = c.mc
    return doc


def _document(sc, objective, weights, candidates, best, limits, mc_seeds) -> dict:
    base = next((c for c in candidates if c.case is not None), None)
    return {
        "schema_version": 1, "scenario": sc.name, "objective": objective,
        "weights": weights,
        "best": dict(best.params) if best else None,
        "candidates": [_candidate_doc(c) for c in candidates],
        "constraints": limits, "mc_seeds": mc_seeds,
        "design_point": None if base is None else {
            "noise.level": base.case.noise["level"],
            "identify.method": base.case.identify["method"]},
        "matrix_set_aside": sorted(sc.matrix),
        "truth": next((c.prediction.truth for c in candidates if c.prediction), None),
        "rule_of_thumb": _rule_of_thumb(sc, candidates),
    }


# --- output ----------------------------------------------------------------------------------

def _fmt(x, spec=".4f") -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def _conditions_line(doc: dict) -> str:
    cond = doc.get("conditions") or {}
    noise = cond.get("noise") or {}
    if noise.get("mode") == "absolute":
        text = f"noise absolute, std {noise['std']:.4g} {noise['unit']} for every candidate"
    else:
        text = "noise relative (level x each candidate's own output RMS)"
    scaling = cond.get("scaling")
    lim = cond.get("limits") or {}
    limits = ", ".join(f"{ch} {v['value']:.4g} ({v['source']})" for ch, v in lim.items())
    if scaling == "limits":
        text += f"; amplitude scaled to the limits: {limits}"
    else:
        text += f"; amplitude {'at equal input energy' if scaling == 'energy' else 'as given'}"
        text += f"; limits {limits}" if limits else ""
    return text


def _rest_cell(rest) -> str:
    """``y(T) / y'(T) x 1 s`` in % of the peak (``bench.rest``), ``*`` when not at rest."""
    if not rest or rest.get("end_value_fraction") is None:
        return "-"
    return (f"{100 * rest['end_value_fraction']:.2g}/{100 * rest['end_slope_fraction_1s']:.2g}"
            + ("" if rest.get("at_rest") else "*"))


def format_table(doc: dict, rows: int = 15, markdown: bool = False,
                 more_in: str = "tune.md") -> str:
    """The ranked candidates of a ``tune`` document as a fixed-width text (or Markdown) table.

    ``bias``/``var`` split the predicted relative error (:func:`error_split`); ``binding`` is the
    limit that sets each candidate's amplitude. Beyond ``rows`` candidates a note says they are
    in ``more_in`` (a file that holds them all)."""
    keys = list(doc["candidates"][0]["params"]) if doc["candidates"] else []
    scored = list(doc.get("weights") or ERROR_KEYS)
    head = ["rank", *keys, "amplitude", "binding", "objective", "predicted", "bias", "var", "MC",
            *(f"se {QUANTITIES[k].short}" for k in scored), "end % peak", "feasible"]
    lines = []
    for i, c in enumerate(doc["candidates"][:rows], 1):
        pred = c.get("predicted") or {}
        std, split = pred.get("std", {}), pred.get("relative_error_split") or {}
        mc = c.get("monte_carlo")
        lines.append([str(i), *(f"{c['params'][k]}" for k in keys),
                      _fmt((c.get("input") or {}).get("amplitude"), ".4g"),
                      c.get("binding_limit") or "-", _fmt(c["objective"]),
                      _fmt(c["objective_predicted"]), _fmt(split.get("bias")),
                      _fmt(split.get("variance")), _fmt(mc["objective"]) if mc else "-",
                      *(_fmt(std.get(k), ".5f") for k in scored),
                      _rest_cell(pred.get("rest_at_end")),
                      "yes" if c["feasible"] else "no: " + "; ".join(
                          c["violations"] or [c["error"] or ""])])
    if markdown:
        table = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head),
                 *("| " + " | ".join(r) + " |" for r in lines)]
    else:
        widths = [max(len(h), *(len(r[j]) for r in lines)) if lines else len(h)
                  for j, h in enumerate(head)]
        fmt = "  ".join(f"{{:>{w}}}" for w in widths[:-1]) + "  {}"
        table = [fmt.format(*head), *(fmt.format(*r) for r in lines)]
    out = [f"{doc['scenario']}: objective {doc['objective']} (smaller is better), "
           f"{len(doc['candidates'])} candidates, Monte Carlo x {doc['mc_seeds']} on the best"]
    if markdown:
        out.append("")
    out += table
    notes = []
    if doc.get("conditions"):
        notes.append(f"conditions: {_conditions_line(doc)}")
    notes.append("bias + var = predicted relative error (each quantity's error split by "
                 "bias^2 : std^2); binding: the limit that sets the amplitude; end % peak: "
                 "the noise-free record's output / slope x 1 s at its end (bench/rest.py), * "
                 "above 0.5 %: not at rest, frequency-domain fits see leakage")
    checked = sum(1 for c in doc["candidates"] if c.get("monte_carlo"))
    if checked and checked < len(doc["candidates"]):
        notes.append(f"ranks 1-{checked}: the {checked} best predicted feasible candidates, "
                     "checked by Monte Carlo and ranked by its objective; the rest ranked by "
                     "prediction (MC and prediction differ by the Monte Carlo scatter)")
    if len(doc["candidates"]) > rows:
        notes.append(f"... {len(doc['candidates']) - rows} more in {more_in}")
    rot = doc.get("rule_of_thumb")
    if rot:
        notes.append(f"rule of thumb: input.pulse_s = {rot['input.pulse_s']:.3f} s "
                     f"({rot['rule']}, omega = {rot['omega_rad_s']:.3f} rad/s of the truth)")
    notes.append(f"best: {_label(doc['best'])}" if doc["best"]
                 else "best: no feasible candidate")
    if markdown:
        out += [""] + [f"- {n}" for n in notes]
    else:
        out += notes
    return "\n".join(out)


def _plot(doc, out_dir: Path) -> list[Path]:
    from bench.report.plotting import pyplot

    plt = pyplot()
    keys = [k for k in (doc["candidates"][0]["params"] if doc["candidates"] else {})
            if all(isinstance(c["params"][k], int | float) for c in doc["candidates"])]
    if not keys:
        return _plot_bars(plt, doc, out_dir)
    fig, axes = plt.subplots(1, len(keys), figsize=(4.8 * len(keys), 3.6), squeeze=False)
    for ax, key in zip(axes[0], keys, strict=False):
        _profile(ax, doc["candidates"], key)
        ax.set_xlabel(key)
        ax.set_ylabel(doc["objective"])
        ax.grid(True, alpha=0.3)
    rot = doc.get("rule_of_thumb")
    for ax, key in zip(axes[0], keys, strict=False):
        if rot and key == "input.pulse_s":
            ax.axvline(rot["input.pulse_s"], color="0.5", ls=":", label="rule of thumb")
        ax.legend(fontsize=8)
    fig.suptitle(f"{doc['scenario']}: tune (best over the other keys)", fontsize=10)
    return _save_plot(fig, out_dir)


def _plot_bars(plt, doc, out_dir):
    """Candidates that differ in text values (``input.kind=3211,doublet``): one bar each."""
    cands = [c for c in doc["candidates"] if c["objective_predicted"] is not None]
    fig, ax = plt.subplots(figsize=(max(4.8, 0.6 * len(cands)), 3.6))
    ax.bar(range(len(cands)), [c["objective_predicted"] for c in cands],
           color=["C0" if c["feasible"] else "0.7" for c in cands])
    ax.set_xticks(range(len(cands)), [_label(c["params"]) for c in cands], rotation=30,
                  ha="right", fontsize=8)
    ax.set_ylabel(f"{doc['objective']} (predicted)")
    fig.suptitle(f"{doc['scenario']}: tune", fontsize=10)
    return _save_plot(fig, out_dir)


def _save_plot(fig, out_dir):
    from bench.report.plotting import save_figure

    return save_figure(fig, out_dir, "tune", tight=True)


def _profile(ax, candidates, key):
    """Best predicted objective at each value of ``key`` (over the other keys), MC points."""
    for feasible, style in ((True, "o-"), (False, "x")):
        best = {}
        for c in candidates:
            v = c["objective_predicted"]
            if c["feasible"] == feasible and v is not None:
                x = c["params"][key]
                best[x] = min(best.get(x, math.inf), v)
        if best:
            xs = sorted(best)
            ax.plot(xs, [best[x] for x in xs], style, ms=4,
                    label="predicted" if feasible else "predicted, infeasible")
    mc = [(c["params"][key], c["monte_carlo"]["objective"]) for c in candidates
          if c.get("monte_carlo")]
    if mc:
        ax.plot(*zip(*mc, strict=True), "s", mfc="none", ms=8, color="C3", label="Monte Carlo")


def _rebased(raw: dict, base_dir: Path, out_dir: Path) -> dict:
    """``raw`` with its relative file paths rewritten to hold from ``out_dir``: every string of
    ``[plant]`` and ``input.file`` that names an existing file or folder beside the scenario."""
    for table in ("plant", "input"):
        tab = raw.get(table, {})
        for key, value in tab.items():
            if (table == "plant" or key == "file") and isinstance(value, str) and value and (
                    not Path(value).is_absolute()) and (base_dir / value).exists():
                tab[key] = Path(os.path.relpath((base_dir / value).resolve(),
                                                out_dir.resolve())).as_posix()
    return raw


def write_tuned_scenario(sc, params: dict, doc: dict, out_dir: Path) -> Path:
    """Write the scenario with the tuned ``params`` in its tables (its matrix kept, less the
    entries that would override them) and check it loads."""
    raw = copy.deepcopy(sc.raw)
    for key, value in params.items():
        scenario_mod._set_dotted(raw, key, value)
    matrix = raw.get("matrix", {})
    for key in list(matrix):
        values = matrix[key]
        if key in params or (scenario_mod.is_group(values)
                             and any(k in params for v in values for k in v)):
            del matrix[key]
    if not matrix:
        raw.pop("matrix", None)
    raw["name"] = f"{sc.name}-tuned"
    raw["description"] = (f"{sc.description or sc.name}; input tuned by loes-bench tune "
                          f"({doc['objective']}): {_label(params)}")
    _rebased(raw, sc.base_dir, out_dir)
    path = out_dir / f"{sc.path.stem}_tuned.toml"
    header = (f"# Written by `loes-bench tune {sc.path}` ({doc['objective']}).\n"
              f"# Best of {len(doc['candidates'])} candidates: {_label(params)}\n")
    if doc.get("conditions"):
        header += (f"# Chosen under: {_conditions_line(doc)}.\n# The [noise] table below is "
                   "the scenario's own, not tune's.\n")
    path.write_text(header + tomli_w.dumps(raw))
    scenario_mod.load(path)
    return path
