"""What every run of a case shares, built once per process: the plant, the clean record, the
truth LOES (MIL-STD-1797A and complex least squares) and the record's Cramer-Rao bounds.

In turbulence the clean record is the calm one (the stick's response without gusts): the truth
is the calm plant's stick -> output LOES at every severity, and each run simulates its own gust
realisation (``bench.study.harness.run_one``) on the plant :func:`plant_for` gives it. The
record's Cramer-Rao bounds assume white output noise; with the gust response's coloured process
noise in the residual they do not hold and are not reported (:data:`NO_CRLB_IN_TURBULENCE`).

A case with a pilot in the loop shares its pilot with the gain resolved (``bench.pilot``) and
checked to give a stable loop; its clean record is the open-loop response to the excitation,
which the truth and the noise's RMS use; it has no Cramer-Rao bound (the bound is the open-loop
record's, not the closed loop's)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench import forms, plants
from bench import scenario as scenario_mod
from bench.errors import BenchError, PlantError
from bench.identify.base import record_transforms, uniform_grid
from bench.inputs import make_input
from bench.noise import noise_std
from bench.pilot import STEPPED_KINDS, closed_loop, flown_by, resolve_gain
from bench.record import Record
from bench.score.bandwidth import plant_grid
from bench.score.crlb import crlb_bands
from bench.score.truth import complex_ls_truth, explicit_truth, fit_truth, log_grid
from bench.turbulence import Turbulence

__all__ = ["Prepared", "prepare", "prepare_all", "check_plants", "time_grid", "plant_for",
           "NO_CRLB_IN_TURBULENCE"]

NO_CRLB_IN_TURBULENCE = "n/a: coloured process noise (turbulence)"
"""What a turbulent case reports instead of the white-noise Cramer-Rao bound."""


@dataclass
class Prepared:
    """What every run of a case shares: plant, clean record, truth."""

    case: scenario_mod.Case
    plant: object
    time_s: np.ndarray
    clean: object  # bench.plants.base.Simulation
    truth: object  # bench.score.truth.Truth
    truth_cls: object
    truth_omega: np.ndarray  # the truth's log grid, and the plant's response on it
    truth_response: np.ndarray
    crlb: dict  # Cramer-Rao bound of the record at the complex-LS LOES (bench.score.crlb)
    crlb_band: dict  # the same, from the record's DFT bins inside the identifier's band only
    base_dir: Path | None = None  # the scenario's folder: where a worker builds the plant from
    pilot: object = None  # bench.pilot.Pilot with its gain resolved, None when open loop
    # the plant's response on the bandwidth grid (bench.score.bandwidth.plant_grid, reaching
    # past 2 omega_180), q form only; the truth's own grid and band are not changed by it
    bandwidth_omega: np.ndarray | None = None
    bandwidth_response: np.ndarray | None = None


class _Cache:
    """Per-process caches: plants by definition, clean records by record key, truth by key."""

    def __init__(self):
        self.plants, self.records, self.truths = {}, {}, {}

    def plant(self, case, base_dir):
        key = repr(sorted(case.plant.items())) + repr(case.record["rate_hz"])
        if key not in self.plants:
            self.plants[key] = plants.build(case.plant, base_dir, float(case.record["rate_hz"]))
        return self.plants[key]


_CACHE = _Cache()


def time_grid(record: dict) -> np.ndarray:
    """Sample instants (s) of a scenario's ``[record]`` table: ``duration_s x rate_hz`` samples."""
    n = int(round(record["duration_s"] * record["rate_hz"]))
    return np.arange(n) / float(record["rate_hz"])


def plant_for(prep: Prepared):
    """The case's plant: the prepared one, or, in a worker that got the case without it, built
    from the case's plant table and the scenario's folder once per process."""
    if prep.plant is not None:
        return prep.plant
    return _CACHE.plant(prep.case, prep.base_dir)


def prepare(case: scenario_mod.Case, base_dir: Path) -> Prepared:
    """Build (or fetch from the per-process cache) everything the runs of ``case`` share."""
    plant = _CACHE.plant(case, base_dir)
    t = time_grid(case.record)
    if case.record_key not in _CACHE.records:
        u = make_input(case.input["kind"], t, base_dir=base_dir, **case.input_params)
        _CACHE.records[case.record_key] = plant.simulate(t, u)
    clean = _CACHE.records[case.record_key]
    truth_spec = case.truth
    form = forms.get(case.identify.get("form", forms.DEFAULT_FORM))
    if case.truth_key not in _CACHE.truths:
        band = tuple(truth_spec["band_rad_s"])
        if truth_spec["criterion"] == "values":
            truth = explicit_truth(truth_spec["values"], plant.frequency_response, band,
                                   truth_spec["points"], form.name)
        else:
            truth = fit_truth(form.name, plant.frequency_response, band, truth_spec["points"])
        _CACHE.truths[case.truth_key] = truth
    truth = _CACHE.truths[case.truth_key]
    omega = uniform_grid(case.settings.band_rad_s, case.settings.points)
    bounded = form.has_crlb  # the complex-LS truth and the Cramer-Rao bound (bench.score.crlb)
    if bounded:
        u_tr, _ = record_transforms(Record(t, clean.inputs, clean.outputs, clean.hold), omega)
        truth_cls = complex_ls_truth(plant.frequency_response, omega, u_tr, truth.theta)
    else:
        truth_cls = truth
    w_truth = log_grid(truth_spec["band_rad_s"], truth_spec["points"])
    sigma = noise_std(case.noise["level"], case.noise.get("std", 0.0), clean.outputs)
    bound = band_bound = {}
    pilot = _pilot(case, plant, t, clean.inputs)
    if clean.hold == "zoh" and case.calm and pilot is None and bounded:
        bound, band_bound = crlb_bands(truth_cls.theta, t, clean.inputs, sigma,
                                       [None, case.settings.band_rad_s])
    w_bw = plant_grid(truth_spec["band_rad_s"]) if form.name == forms.DEFAULT_FORM else None
    return Prepared(case, plant, t, clean, truth, truth_cls, w_truth,
                    np.asarray(plant.frequency_response(w_truth)), bound, band_bound,
                    Path(base_dir), pilot, w_bw,
                    None if w_bw is None else np.asarray(plant.frequency_response(w_bw)))


def _pilot(case, plant, time_s, excitation):
    """The case's pilot with its gain resolved, its loop flown once without remnant so that an
    unstable loop is a ``PlantError`` here rather than in every run (a JSBSim or FMU loop is
    refused when it diverges to non-finite values within the record)."""
    if case.pilot_model is None:
        return None
    pilot = resolve_gain(case.pilot_model, _rate_response(plant))
    calm = dataclasses.replace(pilot, remnant=0.0)
    if case.plant.get("kind") in STEPPED_KINDS:
        flown_by(plant, calm, time_s, excitation)
    else:
        closed_loop(plant, calm, time_s, excitation)
    return pilot


def _rate_response(plant):
    """The plant's pitch-rate response to the stick (its first output's)."""
    def response(omega):
        h = np.asarray(plant.frequency_response(omega))
        return h if h.ndim == 1 else h[0]
    return response


def _named(sc, exc: BenchError) -> BenchError:
    text = str(exc)
    return type(exc)(text if str(sc.path) in text else f"{sc.path}: {text}")


def check_plants(sc) -> None:
    """Build every case's plant and input (property and variable names checked, trim found,
    CSV inputs read) without fitting truth: what ``validate`` adds to the file's own rules.
    A turbulent case's plant must have a gust path and fly one realisation (its flight
    condition set, inside the Dryden model's range)."""
    flown = set()
    for case in sc.cases:
        try:
            plant = _CACHE.plant(case, sc.base_dir)
            t = time_grid(case.record)
            u = make_input(case.input["kind"], t, base_dir=sc.base_dir, **case.input_params)
        except (PlantError, ValueError) as exc:
            raise _named(sc, exc if isinstance(exc, BenchError) else PlantError(
                f"input: {exc}")) from None
        key = (case.record_key, case.turbulence["severity"])
        if not case.calm and key not in flown:
            flown.add(key)
            _check_turbulence(sc, case, plant, t, u)


def _check_turbulence(sc, case, plant, time_s, inputs) -> None:
    severity = case.turbulence["severity"]
    if not getattr(plant, "has_gust_path", False):
        raise PlantError(f"{sc.path}: turbulence.severity: {severity!r} needs a plant with a "
                         f"gust path, and this {case.plant['kind']} plant has none "
                         "(bench.plants.base)")
    try:
        plant.simulate(time_s, inputs, turbulence=Turbulence(severity, 0))
    except PlantError as exc:  # it names its own field (a flight condition, an altitude)
        raise _named(sc, exc) from None


def prepare_all(sc, progress=None) -> dict:
    """Every case's prepared data (plants built, names checked, truth fitted), before anything
    is written: a plant that cannot be built is one error naming the scenario file.
    ``progress()`` is called after each case."""
    check_plants(sc)
    preps = {}
    for case in sc.cases:
        try:
            preps[case.index] = prepare(case, sc.base_dir)
        except PlantError as exc:
            raise _named(sc, exc) from None
        if progress:
            progress()
    return preps
