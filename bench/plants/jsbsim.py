"""JSBSim plant: a trimmed JSBSim aircraft (flight-control system included) driven by one input.

Conventions (see also ``bench/plants/base.py``):

* **Input.** ``inputs[k]`` is added to the *trim value* of ``input_property`` at ``time_s[k]`` and
  held until ``time_s[k+1]``: ``property = trim + input_sign * inputs[k]``. JSBSim's positive
  ``fcs/elevator-cmd-norm`` moves the elevator trailing edge down, i.e. pushes the nose *down*;
  the bench's default ``input_sign = -1`` makes a positive bench input a *pull* (nose up), so
  q/stick has a positive gain like the classical pitch-rate LOES.
* **Output.** ``outputs[k] = y(t_k) - y_trim`` with ``y = output_property``, sampled before
  ``inputs[k]`` acts. The output is a perturbation from trim, as the transfer-function plant
  responds from rest; the trim values are in ``Simulation.info`` (``trim_output``...).
* **Rates.** The record rate ``rate_hz`` is fixed when the plant is built. JSBSim integrates with
  ``steps_per_sample = max(1, round(sim_rate_hz / rate_hz))`` steps per record sample, so the
  effective integration rate is ``steps_per_sample * rate_hz`` (120 Hz asked at a 32 Hz record:
  4 steps, 128 Hz). Every record instant is then an integration instant and the held input
  changes exactly there; nothing is interpolated.
* **Channels** (absolute values, on the record grid): ``nz_g`` = -``accelerations/n-pilot-z-norm``
  (load factor at the pilot, positive up, 1 in level flight), ``nz_cg_g`` =
  ``accelerations/Nz`` (load factor at the c.g., positive up: the ``nz`` output of
  ``[plant] outputs``), ``alpha_rad``, ``theta_rad``,
  ``q_rad_s`` (``velocities/q-rad_sec``, inertial: what a rate gyro measures), ``q_aero_rad_s``
  (``velocities/q-aero-rad_sec``, air-relative: ``q`` minus turbulence's pitch rate; the F-16's
  pitch control law and its aerodynamic damping use this one, see ``f16.xml``),
  ``turb_down_ft_s`` (``atmosphere/turb-down-fps``, turbulence's vertical velocity, positive
  down), ``elevator`` (``elevator_property``), ``command`` (the value written to
  ``input_property``), the lateral-directional ones below, plus any
  ``channels = { name = "property" }`` of the table.
* **Lateral-directional axis.** Inputs: ``input_property = "fcs/aileron-cmd-norm"`` (lateral
  stick, -1..1; JSBSim's positive command rolls right, so ``input_sign = 1`` makes a positive
  bench input a right roll and p/Fas a positive gain) or ``"fcs/rudder-cmd-norm"`` (pedal,
  -1..1; JSBSim's positive command yaws the nose left, sideslip positive: beta/Frp has a positive
  gain with ``input_sign = 1``). Outputs (and channels, absolute): ``p_rad_s``
  (``velocities/p-rad_sec``, body-axis roll rate, inertial: a rate gyro), ``r_rad_s``
  (``velocities/r-rad_sec``, body-axis yaw rate), ``beta_rad`` (``aero/beta-rad``, sideslip
  angle, air-relative, positive with the wind from the right: a sideslip vane), ``phi_rad``
  (``attitude/phi-rad``, bank angle). For the limit fractions of a lateral record set
  ``elevator_property`` to the surface the input moves (``fcs/left-aileron-pos-norm``,
  ``fcs/rudder-pos-norm``: the F-16's kinematic actuators, 0.3 s and 0.4 s full travel).
  ``models/f16_lateral.toml`` is the F-16 roll axis at the pitch axis's flight condition. The
  F-16's lateral truth is its measured response (:meth:`JsbsimPlant.frequency_response` from
  the lateral input to the lateral output), as for pitch: no published lateral high-order model
  of this FCS is used. The trim is checked in all six axes (the lateral residuals too).
* **Mass.** ``fuel_freeze = true`` (default) keeps the fuel, hence mass and centre of gravity,
  constant. Without it the F-16 burns ~1 lb/s at 20 000 ft / 300 KCAS and the plant drifts
  measurably within a long record (alpha falls by 0.16 deg in 600 s), so it is not time-invariant.
* **Gear.** JSBSim aircraft load with the gear down; ``gear_down = false`` (default) commands it
  up (``gear/gear-cmd-norm = 0``) before the trim, the cruise configuration.

Trim and state. JSBSim cannot save and restore a trimmed state: ``run_ic()`` resets flight-control
filters and engine spool, and the trim does not update the initial-condition object (measured: a
reset after trim starts 0.036 deg off in alpha). Re-trimming takes 4-6 ms
(loading the model another ~8 ms), so every :meth:`JsbsimPlant.simulate` call resets the plant's
FDM (one per thread, loaded once in its own temporary folder) and re-trims it (see
:class:`_Model` for why the procedure is reset, restore commands, trim). The trim found is
checked to be bit-identical to the plant's reference trim, so two calls with the same input give
bit-identical outputs, also on another thread or after unpickling.

Turbulence. ``simulate(..., turbulence=Turbulence(severity, seed))`` (``bench.plants.base``)
flies JSBSim's own Dryden model (``FGWinds``): ``atmosphere/turb-type`` 4, the Tustin form, whose
vertical-gust spectrum is the Dryden form of ``bench.turbulence`` (type 3, "Milspec", is
MIL-STD-1797A's first-order approximation for ``w_g``, lag ``L_w / (2 V)``: the same variance and
low-frequency level, but 4/3 of the Dryden power well above ``V / L_w``; a table's
``turbulence.model`` still chooses), ``atmosphere/turbulence/milspec/severity``
3 / 4 / 6 for light / moderate / severe (MIL-F-8785C Figure 7's 1e-2, 1e-3, 1e-5 curves, as
FGWinds numbers them) and ``windspeed_at_20ft_AGL-fps`` W20 = 15 / 30 / 45 kt. JSBSim
evaluates these at the altitude above sea level and interpolates its 1000-2000 ft band at the
actual altitude. ``atmosphere/randomseed`` seeds the turbulence: once set it gives FGWinds its own
generator (``simulation/randomseed`` then no longer reaches it), and without it a reused FDM
carries its generator's state from run to run, so it is set on every turbulent run. The filters
start at rest, hence the warm-up of ``bench.turbulence.warmup_s`` before the record. Every
simulate first restores the fresh model's turbulence settings, so a run without turbulence is
the same bit for bit whatever ran before on the FDM (and so is the trim).

Quiet. Every JSBSim call runs under a capturing :class:`jsbsim.FGLogger` (banner, trim chatter),
with debug level 0, file output disabled and the output path set to a temporary folder; nothing
is written to the working directory. Messages at WARN and above are quoted in a
:class:`~bench.errors.PlantError` when a step fails.

Frequency response. :meth:`JsbsimPlant.frequency_response` is measured, not linearised:
JSBSim's ``FGLinearization`` linearises the airframe's equations of motion and leaves the
flight-control system's dynamics (filters, PID, actuator rate model) out, so it is not the truth
for the closed loop. See :meth:`JsbsimPlant.frequency_response` for the method.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import math
import os
import tempfile
import threading
import time
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bench.checks import did_you_mean, flight_condition_problems, is_number, unknown_key_rule
from bench.errors import PlantError
from bench.plants.base import FlightCondition, Simulation
from bench.turbulence import LOW_ALTITUDE_W20_KT, Turbulence, dryden_vertical, warmup_s

__all__ = ["JsbsimPlant", "validate", "build", "benchmark", "DEFAULTS", "DESCRIPTION", "KEYS",
           "PATH_KEYS", "CHANNELS"]

KIND = "jsbsim"
_FT = 0.3048
_KT = 1852.0 / 3600.0
_FR_METHOD = "jsbsim-chirp-dft-v1"
# Largest relative change of the measured response between the chirp amplitudes A and A/2 that
# still counts as a small-signal (linear) response; the shipped F-16 condition measures 3e-4,
# a chirp big enough to cross the elevator table's kink 2-4 % (frequency_response docstring).
LINEARITY_LIMIT = 0.05

DEFAULTS: dict = {
    "gamma_deg": 0.0,
    "sim_rate_hz": 120.0,
    "input_property": "fcs/elevator-cmd-norm",
    "output_property": "velocities/q-rad_sec",
    "input_sign": -1.0,
    "elevator_property": "fcs/elevator-pos-norm",
    "fuel_freeze": True,
    "gear_down": False,
    "fr_amplitude": 2e-4,
}
"""Defaults of the optional keys (the flight condition itself has none)."""

# The table used by benchmark() and as the documented reference condition (models/f16.toml).
_REFERENCE_TABLE = {"kind": KIND, "aircraft": "f16", "altitude_ft": 20000.0,
                    "airspeed_kcas": 300.0}

_STANDARD_CHANNELS = {
    "nz_g": "accelerations/n-pilot-z-norm",
    "nz_cg_g": "accelerations/Nz",
    "alpha_rad": "aero/alpha-rad",
    "theta_rad": "attitude/theta-rad",
    "q_rad_s": "velocities/q-rad_sec",
    "q_aero_rad_s": "velocities/q-aero-rad_sec",
    "turb_down_ft_s": "atmosphere/turb-down-fps",
    # lateral-directional (module docstring)
    "p_rad_s": "velocities/p-rad_sec",
    "r_rad_s": "velocities/r-rad_sec",
    "beta_rad": "aero/beta-rad",
    "phi_rad": "attitude/phi-rad",
}
_TURBULENCE_MODELS = {"culp": 2, "milspec": 3, "tustin": 4}  # FGWinds::tType
# FGWinds' probability-of-exceedance index for each severity (FGWinds.h: 3 light, 4 moderate,
# 6 severe; MIL-F-8785C Figure 7's 1e-2, 1e-3 and 1e-5 curves).
_SEVERITY_INDEX = {"light": 3, "moderate": 4, "severe": 6}
_TURBULENCE_PROPERTIES = ("atmosphere/turb-type", "atmosphere/turbulence/milspec/severity",
                          "atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps")
_TURBULENCE_KEYS = {"model", "severity", "windspeed_20ft_kts", "seed"}
_FC_KEYS = ("category", "class", "description")  # the condition itself is given by the keys above
_SEED_MODULUS = 2**31 - 1
# Trim residuals JSBSim's trim accepts are far below these; above them the "trim" is not one.
_TRIM_MAX_ACCEL_FT_S2 = 0.05  # udot, vdot, wdot
_TRIM_MAX_QDOT_RAD_S2 = 1e-3  # pdot, qdot, rdot


# --------------------------------------------------------------------------------------------
# table validation
# --------------------------------------------------------------------------------------------

def _number_rule(lo: float, hi: float, *, lo_open: bool = False):
    def check(value) -> str | None:
        if not is_number(value):
            return f"must be a number, got {value!r}"
        if (value <= lo if lo_open else value < lo) or value > hi:
            bracket = "(" if lo_open else "["
            return f"must be in {bracket}{lo:g}, {hi:g}], got {value!r}"
        return None
    return check


def _property_rule(value) -> str | None:
    if not isinstance(value, str) or not value.strip() or " " in value:
        return f"must be a JSBSim property name such as 'fcs/elevator-cmd-norm', got {value!r}"
    return None


def _aircraft_rule(value) -> str | None:
    if not isinstance(value, str) or not value.strip():
        return f"must be a shipped JSBSim aircraft name or a folder path, got {value!r}"
    return None


def _sign_rule(value) -> str | None:
    if value not in (1, -1) or isinstance(value, bool):
        return f"must be 1 or -1, got {value!r}"
    return None


def _bool_rule(value) -> str | None:
    return None if isinstance(value, bool) else f"must be true or false, got {value!r}"


def _limits_rule(value) -> str | None:
    if (not isinstance(value, list | tuple) or len(value) != 2
            or not all(is_number(v) for v in value) or not value[0] < value[1]):
        return f"must be [min, max] with min < max, got {value!r}"
    return None


_RULES = {
    "kind": lambda v: None if v == KIND else f"must be {KIND!r}, got {v!r}",
    "model": lambda v: None if isinstance(v, str) else f"must be a file path, got {v!r}",
    "aircraft": _aircraft_rule,
    "altitude_ft": _number_rule(-1000.0, 100000.0),
    "airspeed_kcas": _number_rule(0.0, 2000.0, lo_open=True),
    "mach": _number_rule(0.0, 10.0, lo_open=True),
    "gamma_deg": _number_rule(-90.0, 90.0),
    "sim_rate_hz": _number_rule(1.0, 10000.0),
    "input_property": _property_rule,
    "output_property": _property_rule,
    "input_sign": _sign_rule,
    "elevator_property": _property_rule,
    "elevator_rate_limit_per_s": _number_rule(0.0, 1e6, lo_open=True),
    "elevator_limits": _limits_rule,
    "fuel_freeze": _bool_rule,
    "gear_down": _bool_rule,
    "fr_amplitude": _number_rule(0.0, 1.0, lo_open=True),
    "channels": None,          # checked by _channel_problems
    "flight_condition": None,  # checked by _subtable_problems
    "turbulence": None,        # checked by _subtable_problems
}

# plant-kind declarations (bench.plants)
DESCRIPTION = ("a JSBSim aircraft trimmed at one flight condition, its flight-control system "
               "included, from one input property to one output property")
KEYS = tuple(_RULES)
PATH_KEYS = ()  # aircraft may name a folder; plant.model is the scenario's own
CHANNELS = {"nz": "nz_g", "alpha": "alpha_rad"}
# [plant] outputs = ["q", "nz"] (bench.plants.outputs): nz/Fes of MIL-STD-1797A's pitch forms is
# the load factor at the c.g. (App. A: nz/Fes = K_n e^(-tau_n s) / short-period denominator, the
# short-period approximation nz = V/g gamma-dot); at the pilot station the pitch acceleration
# adds l_x q-dot / g, a numerator the form does not have
# the lateral-directional outputs (module docstring): the lateral forms' ``[plant] outputs =
# ["p", "beta"]`` with output_property = "velocities/p-rad_sec", or beta first from the pedal
OUTPUT_CHANNELS = {"nz": "nz_cg_g", "p": "p_rad_s", "beta": "beta_rad", "r": "r_rad_s",
                   "phi": "phi_rad"}
SMALL_SIGNAL_AMPLITUDE = 2e-4  # the default fr_amplitude, the chirp of measured truth
_PULLUP_NLF = (1.05, 1.1)  # load factors of the pull-up trims for steady_n_alpha


def _channel_problems(value, prefix: str) -> list[str]:
    if not isinstance(value, dict):
        return [f"{prefix}: must be a table of name = \"property\", got {value!r}"]
    problems = []
    for name, prop in value.items():
        if name in _STANDARD_CHANNELS or name in ("elevator", "command", "output"):
            problems.append(f"{prefix}.{name}: is a standard channel, choose another name")
        rule = _property_rule(prop)
        if rule:
            problems.append(f"{prefix}.{name}: {rule}")
    return problems


def _subtable_problems(key: str, value, prefix: str) -> list[str]:
    if key == "flight_condition":
        return [f"plant.{k}: {rule}" for k, rule in flight_condition_problems(value, _FC_KEYS)]
    if not isinstance(value, dict):
        return [f"{prefix}: must be a table, got {value!r}"]
    problems = [f"{prefix}.{sub}: {unknown_key_rule(sub, _TURBULENCE_KEYS)}"
                for sub in value if sub not in _TURBULENCE_KEYS]
    model = value.get("model", "milspec")
    if model not in _TURBULENCE_MODELS:
        problems.append(f"{prefix}.model: must be one of {sorted(_TURBULENCE_MODELS)}, "
                        f"got {model!r}")
    checks = {"severity": _number_rule(0, 7), "windspeed_20ft_kts": _number_rule(0.0, 200.0),
              "seed": _number_rule(0, 2**63)}
    for sub, rule in checks.items():
        if sub in value:
            message = rule(value[sub])
            if message:
                problems.append(f"{prefix}.{sub}: {message}")
    if "seed" in value and not isinstance(value["seed"], int):
        problems.append(f"{prefix}.seed: must be an integer, got {value['seed']!r}")
    return problems


@functools.lru_cache(maxsize=1)
def _shipped_aircraft() -> list[str]:
    root = Path(_default_root())
    return sorted(p.name for p in (root / "aircraft").iterdir()
                  if (p / f"{p.name}.xml").is_file())


def _default_root() -> str:
    import jsbsim

    return jsbsim.get_default_root_dir()


def _aircraft_location(name: str, base_dir: Path) -> tuple[Path, str] | str:
    """(aircraft folder's parent, model name), or a problem text."""
    looks_like_path = "/" in name or "\\" in name or name.startswith(".")
    candidate = Path(name).expanduser()
    if not candidate.is_absolute():
        candidate = base_dir / candidate
    if looks_like_path or (candidate.is_dir() and name not in _shipped_aircraft()):
        folder = candidate.resolve()
        if not (folder / f"{folder.name}.xml").is_file():
            return (f"aircraft folder {str(folder)!r} must hold {folder.name}.xml "
                    "(a JSBSim aircraft folder is named after its model file)")
        return folder.parent, folder.name
    shipped = _shipped_aircraft()
    if name not in shipped:
        hint = did_you_mean(name, shipped, n=3)
        return f"{name!r} is not a JSBSim aircraft shipped with jsbsim{hint}"
    return Path(_default_root()) / "aircraft", name


def _merged(table: dict, base_dir: Path) -> tuple[dict, Path, list[str]]:
    """Merge a ``model = "file.toml"`` into the table (inline keys win); paths of the file's
    aircraft are relative to the file."""
    if "model" not in table or not isinstance(table["model"], str):
        return dict(table), base_dir, []
    import tomllib

    path = Path(table["model"])
    path = path if path.is_absolute() else base_dir / path
    try:
        with open(path, "rb") as stream:
            data = tomllib.load(stream)
    except (OSError, ValueError) as exc:  # TOMLDecodeError, not UTF-8, a NUL in the name
        return dict(table), base_dir, [f"plant.model: cannot read {str(path)!r}: {exc}"]
    data = data.get("plant", data)
    merged = {**data, **{k: v for k, v in table.items() if k != "model"}}
    aircraft_dir = path.parent if "aircraft" not in table else base_dir
    return merged, aircraft_dir, []


def validate(table: dict, where: str, base_dir: Path) -> list[str]:
    """Every problem of a ``kind = "jsbsim"`` plant table, one line each, without running JSBSim.

    Parameters
    ----------
    table : dict
        The ``[plant]`` table (a ``model = "file.toml"`` key is merged in first).
    where : str
        Prefix naming the file, e.g. ``"scenarios/f16.toml"``.
    base_dir : pathlib.Path
        Folder that relative paths (model file, aircraft folder) are relative to.

    Returns
    -------
    list of str
        ``"WHERE: plant.KEY: rule"`` lines; empty when the table is valid. Property names are
        checked against the model's catalogue only by :func:`build` (that needs the model).

    Example
    -------
    >>> validate({"kind": "jsbsim", "aircraft": "f16", "altitude_ft": 2e4,
    ...           "airspeed_kts": 300}, "s.toml", Path("."))[0]
    "s.toml: plant.airspeed_kts: unknown key (did you mean 'airspeed_kcas'?)"
    """
    table, aircraft_dir, problems = _merged(table, Path(base_dir))
    for key, value in table.items():
        prefix = f"plant.{key}"
        if key not in _RULES:
            problems.append(f"{prefix}: {unknown_key_rule(key, _RULES)}")
        elif key == "channels":
            problems += _channel_problems(value, prefix)
        elif key in ("flight_condition", "turbulence"):
            problems += _subtable_problems(key, value, prefix)
        else:
            message = _RULES[key](value)
            if message:
                problems.append(f"{prefix}: {message}")
    for key in ("aircraft", "altitude_ft"):
        if key not in table:
            problems.append(f"plant.{key}: is required for kind = 'jsbsim'")
    speeds = [k for k in ("airspeed_kcas", "mach") if k in table]
    if len(speeds) != 1:
        problems.append("plant.airspeed_kcas: give exactly one of airspeed_kcas or mach, got "
                        f"{speeds or 'neither'}")
    if isinstance(table.get("aircraft"), str) and not _aircraft_rule(table["aircraft"]):
        try:
            located = _aircraft_location(table["aircraft"], aircraft_dir)
        except OSError as exc:  # a name too long for the file system
            located = f"not a usable aircraft folder ({exc})"
        if isinstance(located, str):
            problems.append(f"plant.aircraft: {located}")
    return [f"{where}: {p}" for p in problems]


# --------------------------------------------------------------------------------------------
# resolved configuration
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Config:
    aircraft: str
    aircraft_path: str        # folder holding the aircraft folder
    shipped: bool
    altitude_ft: float
    airspeed_kcas: float | None
    mach: float | None
    gamma_deg: float
    sim_rate_hz: float
    rate_hz: float
    steps_per_sample: int
    input_property: str
    output_property: str
    input_sign: float
    elevator_property: str
    elevator_rate_limit_per_s: float | None
    elevator_limits: tuple[float, float] | None
    fuel_freeze: bool
    gear_down: bool
    fr_amplitude: float
    channels: dict[str, str]
    category: str | None
    description: str
    turbulence: dict | None = field(default=None)
    aircraft_class: str | None = None

    @property
    def dt_s(self) -> float:
        return 1.0 / (self.steps_per_sample * self.rate_hz)

    def condition_text(self) -> str:
        speed = (f"{self.airspeed_kcas:g} KCAS" if self.airspeed_kcas is not None
                 else f"Mach {self.mach:g}")
        return f"{self.altitude_ft:g} ft, {speed}, gamma {self.gamma_deg:g} deg"


def _resolve(table: dict, base_dir: Path, rate_hz: float) -> _Config:
    problems = validate(table, "plant", Path(base_dir))
    if problems:
        # validate() prefixes "plant: plant.KEY"; keep one "plant.KEY" per problem.
        lines = [p.removeprefix("plant: ") for p in problems]
        more = f" (and {len(lines) - 1} more problem(s))" if len(lines) > 1 else ""
        raise PlantError(lines[0] + more)
    if not is_number(rate_hz) or rate_hz <= 0:
        raise PlantError(f"record rate_hz must be a positive number, got {rate_hz!r}")
    table, aircraft_dir, _ = _merged(table, Path(base_dir))
    opt = {**DEFAULTS, **table}
    if float(opt["sim_rate_hz"]) < float(rate_hz):
        raise PlantError(f"plant.sim_rate_hz: {opt['sim_rate_hz']:g} Hz is below the record's "
                         f"rate_hz {float(rate_hz):g} Hz; JSBSim integrates at least once per "
                         "sample")
    parent, name = _aircraft_location(table["aircraft"], aircraft_dir)
    shipped = Path(parent) == Path(_default_root()) / "aircraft"
    fc = table.get("flight_condition", {})
    speed = (f"{table['airspeed_kcas']:g} KCAS" if "airspeed_kcas" in table
             else f"Mach {table['mach']:g}")
    limits = table.get("elevator_limits")
    return _Config(
        aircraft=name if shipped else str(Path(parent) / name),
        aircraft_path=str(parent),
        shipped=shipped,
        altitude_ft=float(table["altitude_ft"]),
        airspeed_kcas=float(table["airspeed_kcas"]) if "airspeed_kcas" in table else None,
        mach=float(table["mach"]) if "mach" in table else None,
        gamma_deg=float(opt["gamma_deg"]),
        sim_rate_hz=float(opt["sim_rate_hz"]),
        rate_hz=float(rate_hz),
        steps_per_sample=max(1, round(float(opt["sim_rate_hz"]) / float(rate_hz))),
        input_property=opt["input_property"],
        output_property=opt["output_property"],
        input_sign=float(opt["input_sign"]),
        elevator_property=opt["elevator_property"],
        elevator_rate_limit_per_s=(float(table["elevator_rate_limit_per_s"])
                                   if "elevator_rate_limit_per_s" in table else None),
        elevator_limits=(float(limits[0]), float(limits[1])) if limits else None,
        fuel_freeze=bool(opt["fuel_freeze"]),
        gear_down=bool(opt["gear_down"]),
        fr_amplitude=float(opt["fr_amplitude"]),
        channels=dict(table.get("channels", {})),
        category=fc.get("category"),
        aircraft_class=fc.get("class"),
        description=fc.get("description",
                           f"{name} {table['altitude_ft']:g} ft {speed}"),
        turbulence=dict(table["turbulence"]) if "turbulence" in table else None,
    )


# --------------------------------------------------------------------------------------------
# JSBSim sessions
# --------------------------------------------------------------------------------------------

def _capturing_logger():
    import jsbsim

    class _Capture(jsbsim.FGLogger):
        """Keeps JSBSim's log records instead of printing them."""

        def __init__(self) -> None:
            super().__init__()
            self.records: list[tuple[int, str]] = []
            self._level = 0
            self._parts: list[str] = []

        def set_level(self, level) -> None:
            self._level, self._parts = int(level), []

        def file_location(self, filename, line) -> None:
            self._parts.append(f"{filename}:{line}: ")

        def message(self, message) -> None:
            self._parts.append(message)

        def format(self, format) -> None:  # noqa: A002 - name fixed by FGLogger
            pass

        def flush(self) -> None:
            text = " ".join("".join(self._parts).split())
            if text:
                self.records.append((self._level, text))
            self._parts = []

        def warnings(self) -> str:
            warn = int(jsbsim.LogLevel.WARN)
            return "; ".join(text for level, text in self.records if level >= warn)

    return _Capture()


@contextlib.contextmanager
def _quiet() -> Iterator:
    """Route JSBSim's log to a capturing logger for the current thread, then restore."""
    import jsbsim

    previous = jsbsim.get_logger()
    capture = _capturing_logger()
    jsbsim.set_logger(capture)
    try:
        yield capture
    finally:
        jsbsim.set_logger(previous)


@dataclass
class _Trim:
    """The trimmed state as JSBSim found it; compared bit for bit on every re-trim."""

    values: dict[str, float]


_TRIM_RECORD = ("aero/alpha-rad", "attitude/theta-rad", "velocities/u-fps", "velocities/w-fps",
                "fcs/pitch-trim-cmd-norm", "fcs/throttle-cmd-norm")


def _catalogue(fdm) -> dict[str, str]:
    """Property name -> access flags ("R", "W", "RW") from the model's catalogue."""
    entries = {}
    for entry in fdm.get_property_catalog():
        name, _, flags = entry.partition(" (")
        entries[name] = flags.rstrip(")")
    return entries


def _load(cfg: _Config, output_dir: str, log):
    """A new FGFDMExec with the model loaded, file output off and pointed at ``output_dir``."""
    import jsbsim

    fdm = jsbsim.FGFDMExec(_default_root(), None)
    fdm.set_debug_level(0)
    fdm.disable_output()
    fdm.set_output_path(output_dir)
    fdm.set_aircraft_path(cfg.aircraft_path)
    try:
        loaded = fdm.load_model(Path(cfg.aircraft).name)
    except jsbsim.BaseError as exc:
        raise PlantError(f"plant.aircraft: JSBSim cannot load {cfg.aircraft!r}: "
                         f"{exc}; {log.warnings()}") from None
    if not loaded:
        raise PlantError(f"plant.aircraft: JSBSim cannot load {cfg.aircraft!r}: "
                         f"{log.warnings() or 'load_model failed'}")
    fdm.set_dt(cfg.dt_s)
    return fdm


class _Model:
    """A loaded FDM that can be re-trimmed any number of times with bit-identical results.

    JSBSim's trim starts from the current state and control values, and a freshly loaded model
    differs from a reset used one in hidden state (kinematic outputs, gear), so the first trim
    of a fresh model is not bitwise repeatable on the same FDM. The model is therefore trimmed
    once on loading (a warm-up) and every :meth:`trim` resets all models, restores the fresh
    model's fcs/ commands and trims again: every such trim, on any FDM, lands on the same bits
    (checked against the plant's reference trim on each use).
    """

    def __init__(self, cfg: _Config, output_dir: str, log) -> None:
        self.cfg = cfg
        self.fdm = _load(cfg, output_dir, log)
        self.controls = _control_snapshot(self.fdm)
        self.calm = {name: self.fdm[name] for name in _TURBULENCE_PROPERTIES}
        _trim(self.fdm, cfg, log)

    def trim(self, log):
        fdm = self.fdm
        for name, value in self.calm.items():  # a previous run's turbulence must not linger
            fdm[name] = value
        fdm.reset_to_initial_conditions(0)
        for name, value in self.controls.items():
            fdm[name] = value
        _trim(fdm, self.cfg, log)
        return fdm


@contextlib.contextmanager
def _session(cfg: _Config, *, trim: bool = True) -> Iterator:
    """A fresh FGFDMExec with the model loaded (and trimmed), in its own temporary folder."""
    with tempfile.TemporaryDirectory(prefix="loes-bench-jsbsim-") as tmp, _quiet() as log:
        if trim:
            model = _Model(cfg, tmp, log)
            fdm = model.trim(log)
        else:
            model, fdm = None, _load(cfg, tmp, log)
        try:
            yield fdm
        finally:
            del fdm, model


def _control_snapshot(fdm) -> dict[str, float]:
    """Values of every writable fcs/ property (commands, trims) of a freshly loaded model."""
    names = [name for name, flags in _catalogue(fdm).items()
             if name.startswith("fcs/") and "W" in flags]
    return {name: fdm[name] for name in names}


def _trim(fdm, cfg: _Config, log) -> None:
    import jsbsim

    fdm["gear/gear-cmd-norm"] = 1.0 if cfg.gear_down else 0.0
    fdm["ic/h-sl-ft"] = cfg.altitude_ft
    if cfg.airspeed_kcas is not None:
        fdm["ic/vc-kts"] = cfg.airspeed_kcas
    else:
        fdm["ic/mach"] = cfg.mach
    fdm["ic/gamma-deg"] = cfg.gamma_deg
    fdm.run_ic()
    fdm["propulsion/set-running"] = -1  # engines off would "trim" a glider that then decays
    where = f"aircraft {cfg.aircraft!r} at {cfg.condition_text()}"
    try:
        fdm["simulation/do_simple_trim"] = 1  # full trim (JSBSim tFull)
        failure = None
    except jsbsim.BaseError as exc:
        failure = log.warnings() or str(exc)
    units = {"udot-ft_sec2": "ft/s^2", "wdot-ft_sec2": "ft/s^2", "qdot-rad_sec2": "rad/s^2",
             "vdot-ft_sec2": "ft/s^2", "pdot-rad_sec2": "rad/s^2", "rdot-rad_sec2": "rad/s^2"}
    residual = {name: fdm[f"accelerations/{name}"] for name in units}
    text = ", ".join(f"{k.split('-')[0]} = {v:.3g} {units[k]}" for k, v in residual.items())
    if failure is not None:
        raise PlantError(f"plant: JSBSim cannot trim {where} ({failure}: residual {text}, "
                         f"throttle {fdm['fcs/throttle-cmd-norm']:.2f}); choose a condition "
                         "the aircraft can hold in steady flight")
    linear = [abs(v) for k, v in residual.items() if k.endswith("ft_sec2")]
    angular = [abs(v) for k, v in residual.items() if k.endswith("rad_sec2")]
    if max(linear) > _TRIM_MAX_ACCEL_FT_S2 or max(angular) > _TRIM_MAX_QDOT_RAD_S2:
        raise PlantError(f"plant: JSBSim trim of {where} left residual accelerations {text}")
    fdm["propulsion/fuel_freeze"] = 1 if cfg.fuel_freeze else 0


def _check_properties(cfg: _Config, catalogue: dict[str, str]) -> None:
    wanted = [("plant.input_property", cfg.input_property, "W"),
              ("plant.output_property", cfg.output_property, "R"),
              ("plant.elevator_property", cfg.elevator_property, "R")]
    wanted += [(f"plant.channels.{k}", v, "R") for k, v in cfg.channels.items()]
    wanted += [("(standard channel)", v, "R") for v in _STANDARD_CHANNELS.values()]
    for key, name, access in wanted:
        if name not in catalogue:
            hint = did_you_mean(name, catalogue, n=3)
            raise PlantError(f"{key}: {name!r} is not a property of aircraft {cfg.aircraft!r}"
                             f"{hint}; JSBSim would silently create it")
        if access not in catalogue[name]:
            raise PlantError(f"{key}: property {name!r} of aircraft {cfg.aircraft!r} is not "
                             f"{'writable' if access == 'W' else 'readable'}")


def _actuator_limits(cfg: _Config) -> tuple[float | None, tuple[float, float] | None]:
    """Rate limit (units/s) and position limits of the component that outputs the elevator
    property, read from the aircraft's XML (``<kinematic>`` or ``<actuator>``); table keys win."""
    rate, limits = None, None
    folder = Path(cfg.aircraft_path) / Path(cfg.aircraft).name
    files = [folder / f"{folder.name}.xml", *sorted((folder / "Systems").glob("*.xml"))]
    for path in files:
        try:
            root = ET.parse(path).getroot()
        except (OSError, ET.ParseError):
            continue
        for comp in [*root.iter("kinematic"), *root.iter("actuator")]:
            outputs = {(e.text or "").strip() for e in comp.findall("output")}
            if cfg.elevator_property not in outputs | {comp.get("name", "")}:
                continue
            if comp.tag == "kinematic":
                settings = [(float(s.findtext("position")), float(s.findtext("time")))
                            for s in comp.iter("setting")]
                positions = [p for p, _ in settings]
                pairs = zip(settings, settings[1:], strict=False)
                rates = [abs(p1 - p0) / t1 for (p0, _), (p1, t1) in pairs if t1 > 0]
                rate = min(rates) if rates else None
                limits = (min(positions), max(positions)) if positions else None
            else:
                text = comp.findtext("rate_limit")
                rate = float(text) if text and text.strip()[0].isdigit() else None
                clip = comp.find("clipto")
                if clip is not None:
                    limits = (float(clip.findtext("min")), float(clip.findtext("max")))
    return (cfg.elevator_rate_limit_per_s or rate), (cfg.elevator_limits or limits)


# --------------------------------------------------------------------------------------------
# the plant
# --------------------------------------------------------------------------------------------

def _cache_dir() -> Path:
    env = os.environ.get("LOES_BENCH_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "loes-bench"


def _fundamental_zoh(omega: np.ndarray, dt: float) -> np.ndarray:
    """Fourier transform of a unit sample held for ``dt``: (1 - exp(-j w dt)) / (j w)."""
    return (1.0 - np.exp(-1j * omega * dt)) / (1j * omega)


def _dft(signal: np.ndarray, omega: np.ndarray, dt: float) -> np.ndarray:
    """sum_k signal[k] exp(-j omega t_k) for t_k = k dt, one frequency at a time (memory)."""
    k = np.arange(signal.size) * dt
    return np.array([signal @ np.exp(-1j * w * k) for w in omega])


class JsbsimPlant:
    """A JSBSim aircraft trimmed at one flight condition, seen from one input to one output.

    Build it with :func:`build`; the conventions (sign, rates, channels) are in the module
    docstring.
    """

    kind = KIND

    def __init__(self, cfg: _Config, trim: _Trim, flight_condition: FlightCondition,
                 jsbsim_version: str, rate_limit: float | None,
                 position_limits: tuple[float, float] | None, trim_seconds: float) -> None:
        self._cfg = cfg
        self._trim = trim
        self._rate_limit = rate_limit
        self._position_limits = position_limits
        self._jsbsim_version = jsbsim_version
        self.flight_condition: FlightCondition = flight_condition
        self.trim_seconds = trim_seconds
        self.response_info: dict = {}
        self._local = threading.local()

    # -- identity ----------------------------------------------------------------------------
    def describe(self) -> dict:
        """All keys resolved, the effective integration rate and the JSBSim version."""
        cfg = self._cfg
        return {
            "kind": KIND,
            "aircraft": cfg.aircraft,
            "altitude_ft": cfg.altitude_ft,
            "airspeed_kcas": cfg.airspeed_kcas,
            "mach": cfg.mach,
            "gamma_deg": cfg.gamma_deg,
            "sim_rate_hz": cfg.sim_rate_hz,
            "rate_hz": cfg.rate_hz,
            "steps_per_sample": cfg.steps_per_sample,
            "effective_sim_rate_hz": cfg.steps_per_sample * cfg.rate_hz,
            "input_property": cfg.input_property,
            "output_property": cfg.output_property,
            "input_sign": cfg.input_sign,
            "elevator_property": cfg.elevator_property,
            "elevator_rate_limit_per_s": self._rate_limit,
            "elevator_limits": list(self._position_limits) if self._position_limits else None,
            "fuel_freeze": cfg.fuel_freeze,
            "gear_down": cfg.gear_down,
            "fr_amplitude": cfg.fr_amplitude,
            "channels": dict(sorted(cfg.channels.items())),
            "flight_condition": {"category": cfg.category, "class": cfg.aircraft_class,
                                 "description": cfg.description},
            "turbulence": cfg.turbulence,
            "jsbsim_version": self._jsbsim_version,
        }

    def _hash(self, *extra) -> str:
        text = json.dumps([self.describe(), *extra], sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()

    # -- time domain -------------------------------------------------------------------------
    def _retrim_check(self, fdm) -> None:
        now = {p: fdm[p] for p in _TRIM_RECORD}
        if now != self._trim.values:
            raise PlantError(f"plant: JSBSim re-trim of {self._cfg.aircraft!r} at "
                             f"{self._cfg.condition_text()} did not reproduce the first trim")

    def _set_turbulence(self, fdm, seed: int | None) -> None:
        turb = self._cfg.turbulence
        if not turb:
            return
        seed = int(turb.get("seed", 0) if seed is None else seed) % _SEED_MODULUS
        # Both generators: FGWinds draws from its own, other models from the simulation's.
        fdm["simulation/randomseed"] = seed
        fdm["atmosphere/randomseed"] = seed
        fdm["atmosphere/turb-type"] = _TURBULENCE_MODELS[turb.get("model", "milspec")]
        fdm["atmosphere/turbulence/milspec/severity"] = int(turb.get("severity", 3))
        fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = (
            float(turb.get("windspeed_20ft_kts", 30.0)) * _KT / _FT)

    @property
    def has_gust_path(self) -> bool:
        """Always: JSBSim flies its own turbulence model."""
        return True

    def _apply_turbulence(self, fdm, turbulence: Turbulence) -> int:
        """Set up JSBSim's turbulence for one realisation; the warm-up in record samples."""
        if not turbulence.active:
            return 0
        table = self._cfg.turbulence or {}
        seed = int(turbulence.seed)
        fdm["simulation/randomseed"] = seed
        fdm["atmosphere/randomseed"] = seed
        fdm["atmosphere/turb-type"] = _TURBULENCE_MODELS[table.get("model", "tustin")]
        fdm["atmosphere/turbulence/milspec/severity"] = _SEVERITY_INDEX[turbulence.severity]
        fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = (
            LOW_ALTITUDE_W20_KT[turbulence.severity] * _KT / _FT)
        try:
            model = dryden_vertical(turbulence.severity, self._cfg.altitude_ft * _FT,
                                    self.flight_condition.airspeed_m_s)
        except ValueError as exc:
            raise PlantError(f"plant.altitude_ft: {exc}") from None
        return math.ceil(warmup_s(model) * self._cfg.rate_hz)

    def simulate(self, time_s: np.ndarray, inputs: np.ndarray, *,
                 seed: int | None = None, turbulence: Turbulence | None = None) -> Simulation:
        """Response to ``inputs`` held over each record interval, from trim.

        Parameters
        ----------
        time_s : array (N,)
            Uniform record grid with step ``1 / rate_hz`` (the rate the plant was built for).
        inputs : array (N,)
            Bench input (stick fraction for the default elevator command), added to trim.
        seed : int, optional
            Turbulence seed of a ``turbulence`` table (default its ``seed`` or 0).
        turbulence : bench.turbulence.Turbulence, optional
            One realisation at a severity (module docstring); replaces the table's turbulence.

        Returns
        -------
        Simulation
            ``outputs`` as a perturbation from trim; ``channels`` absolute; ``info`` with
            ``rate_limit_fraction``, ``position_limit_fraction``, ``alpha_peak_excursion_deg``,
            ``nz_peak_excursion_g`` (both from trim), the trim values and, in turbulence,
            ``turbulence_warmup_s``.
        """
        if seed is not None and turbulence is not None:
            raise TypeError("simulate: give seed (of the table's turbulence) or turbulence, "
                            "not both")
        time_s, inputs = self._check_grid(time_s, inputs)
        with _quiet() as log:
            fdm = self._reusable_model(log).trim(log)
            self._retrim_check(fdm)
            if turbulence is None:
                self._set_turbulence(fdm, seed)
                warmup = 0
            else:
                warmup = self._apply_turbulence(fdm, turbulence)
            names, values, trim_row = self._run_record(fdm, inputs, warmup)
        sim = self._package(time_s, inputs, names, values, trim_row)
        if warmup:
            sim.info["turbulence_warmup_s"] = warmup / self._cfg.rate_hz
        return sim

    def fly(self, time_s: np.ndarray, excitation: np.ndarray, pilot, *, remnant=None,
            turbulence: Turbulence | None = None) -> Simulation:
        """The aircraft flown by ``pilot`` (a resolved :class:`bench.pilot.Pilot`) holding the
        trim attitude, ``excitation`` added to its stick (``bench.pilot.flown_by``).

        At each record instant the pilot perceives ``attitude/theta-rad`` minus its trim value
        (:class:`bench.pilot.DiscretePilot`); the stick it returns (bench units, pilot +
        ``remnant[k]`` + ``excitation[k]``) is held over the next record interval like an
        open-loop input. In turbulence the pilot also flies the warm-up, with no excitation and
        no remnant. ``Simulation.inputs`` is the stick; ``channels`` add the pilot's
        (``bench.pilot.stepped_channels``).
        """
        from bench.pilot import DiscretePilot, stepped_channels

        time_s, excitation = self._check_grid(time_s, excitation)
        n = excitation.size
        with _quiet() as log:
            fdm = self._reusable_model(log).trim(log)
            self._retrim_check(fdm)
            warmup = 0 if turbulence is None else self._apply_turbulence(fdm, turbulence)
            if turbulence is None:
                self._set_turbulence(fdm, None)
            pad = np.zeros(warmup)
            stepper = DiscretePilot(pilot, 1.0 / self._cfg.rate_hz,
                                    np.concatenate([pad, excitation]),
                                    None if remnant is None else np.concatenate(
                                        [pad, np.asarray(remnant, dtype=float)]))
            names, values, trim_row, stick, theta = self._run_piloted(fdm, stepper, warmup, n)
        sim = self._package(time_s, stick, names, values, trim_row)
        sim.channels.update(stepped_channels(pilot, excitation, remnant, stick, theta))
        sim.info["pilot_gain"] = float(pilot.gain)
        if warmup:
            sim.info["turbulence_warmup_s"] = warmup / self._cfg.rate_hz
        return sim

    def _run_piloted(self, fdm, stepper, warmup: int, n: int):
        """:meth:`_run_record` with the stick computed by ``stepper`` at each record instant;
        also returns the stick and the perceived attitude of the record's samples."""
        cfg = self._cfg
        props = {"output": cfg.output_property, **_STANDARD_CHANNELS,
                 "elevator": cfg.elevator_property, "command": cfg.input_property,
                 **cfg.channels}
        manager = fdm.get_property_manager()
        getters = [manager.get_node(p).get_double_value for p in props.values()]
        command = manager.get_node(cfg.input_property)
        set_command = command.set_double_value
        elevator = manager.get_node(cfg.elevator_property).get_double_value
        attitude = manager.get_node(_STANDARD_CHANNELS["theta_rad"]).get_double_value
        run, n_sub = fdm.run, cfg.steps_per_sample - 1
        base, sign = command.get_double_value(), cfg.input_sign
        theta_trim = attitude()
        trim_row = np.array([g() for g in getters] + [elevator()])
        total = warmup + n
        rows, sticks, thetas = [], np.empty(n), np.empty(n)
        before = elevator()
        for k in range(total):
            theta = attitude() - theta_trim
            u = stepper.step(theta)
            if k >= warmup:
                rows.append([g() for g in getters] + [before])
                sticks[k - warmup], thetas[k - warmup] = u, theta
            if k == total - 1:
                break
            set_command(base + sign * u)
            for _ in range(n_sub):
                run()
            before = elevator()
            if not run():
                raise PlantError(f"plant: JSBSim stopped at t = {(k + 1 - warmup) / cfg.rate_hz:g}"
                                 " s with the pilot in the loop")
        values = np.array(rows)
        if not np.isfinite(values).all():
            raise PlantError(f"plant: JSBSim diverged with the pilot in the loop (non-finite "
                             f"{cfg.output_property}): lower pilot.gain")
        return list(props), values, trim_row, sticks, thetas

    def _reusable_model(self, log) -> _Model:
        """This thread's FDM, loaded once (in its own temporary folder, removed with the plant).

        Re-using it after ``reset_to_initial_conditions`` and a re-trim gives outputs
        bit-identical to a freshly loaded model (checked by the tests) and saves the ~8 ms load.
        """
        local = self._local
        if getattr(local, "model", None) is None:
            local.tmp = tempfile.TemporaryDirectory(prefix="loes-bench-jsbsim-")
            local.model = _Model(self._cfg, local.tmp.name, log)
        return local.model

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        del state["_local"]  # an FGFDMExec cannot be pickled; a copy loads its own
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._local = threading.local()

    def _check_grid(self, time_s, inputs) -> tuple[np.ndarray, np.ndarray]:
        time_s = np.asarray(time_s, dtype=float)
        inputs = np.asarray(inputs, dtype=float)
        if time_s.ndim != 1 or time_s.shape != inputs.shape or time_s.size < 2:
            raise PlantError(f"time_s and inputs must be 1-D of one length >= 2, got "
                             f"{time_s.shape} and {inputs.shape}")
        if not (np.isfinite(time_s).all() and np.isfinite(inputs).all()):
            raise PlantError("time_s and inputs must be finite")
        step = np.diff(time_s)
        expected = 1.0 / self._cfg.rate_hz
        if np.max(np.abs(step - expected)) > 1e-6 * expected:
            raise PlantError(f"time_s must be uniform with step 1/{self._cfg.rate_hz:g} s (the "
                             f"record rate this plant was built for), got steps "
                             f"{step.min():.6g}..{step.max():.6g} s")
        return time_s, inputs

    def _run_record(self, fdm, inputs: np.ndarray,
                    warmup: int = 0) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Step JSBSim over ``warmup`` record samples at trim input, then over the record; rows
        hold the channels at t_k plus the elevator position one integration step before t_k
        (for the rate-limit test). Also returns the row at trim (the first row without
        warm-up)."""
        cfg = self._cfg
        props = {"output": cfg.output_property, **_STANDARD_CHANNELS,
                 "elevator": cfg.elevator_property, "command": cfg.input_property,
                 **cfg.channels}
        manager = fdm.get_property_manager()
        getters = [manager.get_node(p).get_double_value for p in props.values()]
        command = manager.get_node(cfg.input_property)
        set_command = command.set_double_value
        elevator = manager.get_node(cfg.elevator_property).get_double_value
        run, n_sub = fdm.run, cfg.steps_per_sample - 1
        base, sign = command.get_double_value(), cfg.input_sign
        rows = [[g() for g in getters] + [elevator()]]
        trim_row = np.array(rows[0])
        for step in range(warmup * cfg.steps_per_sample):
            if not run():
                raise PlantError(f"plant: JSBSim stopped in the turbulence warm-up at step "
                                 f"{step}")
        if warmup:
            rows = [[g() for g in getters] + [elevator()]]
        for k, value in enumerate(inputs[:-1].tolist(), start=1):
            set_command(base + sign * value)
            for _ in range(n_sub):
                run()
            before = elevator()
            if not run():
                raise PlantError(f"plant: JSBSim stopped at t = {k / cfg.rate_hz:g} s")
            row = [g() for g in getters]
            row.append(before)
            rows.append(row)
        values = np.array(rows)
        if not np.isfinite(values).all():
            raise PlantError(f"plant: JSBSim diverged (non-finite {cfg.output_property})")
        return list(props), values, trim_row

    def _package(self, time_s, inputs, names, values, trim_row) -> Simulation:
        col = {name: values[:, i] for i, name in enumerate(names)}
        trim = dict(zip(names, trim_row.tolist(), strict=False))
        trim["nz_g"] = -trim["nz_g"]
        channels = {name: col[name].copy() for name in names if name != "output"}
        channels["nz_g"] = -channels["nz_g"]
        info = {f"trim_{name}": float(trim[name]) for name in
                ("alpha_rad", "theta_rad", "nz_g", "elevator", "command")}
        info["trim_output"] = float(trim["output"])
        info["alpha_peak_excursion_deg"] = float(
            np.degrees(np.max(np.abs(channels["alpha_rad"] - trim["alpha_rad"]))))
        info["nz_peak_excursion_g"] = float(np.max(np.abs(channels["nz_g"] - trim["nz_g"])))
        for name in ("beta", "phi"):  # lateral small-signal check, from trim
            info[f"{name}_peak_excursion_deg"] = float(np.degrees(
                np.max(np.abs(channels[f"{name}_rad"] - trim[f"{name}_rad"]))))
        info["rate_limit_fraction"], info["position_limit_fraction"] = self._limit_fractions(
            channels["elevator"], values[:, -1])
        info["steps_per_sample"] = float(self._cfg.steps_per_sample)
        return Simulation(time_s=time_s, inputs=inputs, outputs=col["output"] - trim["output"],
                          hold="zoh", channels=channels, info=info)

    def _limit_fractions(self, position: np.ndarray, before: np.ndarray) -> tuple[float, float]:
        """Fractions of record samples with the elevator on its rate / position limit (NaN when
        the limit is unknown). On the rate limit: it moved >= 99% of the limit in the last
        integration step; on a position limit: within 0.1% of travel of a stop."""
        rate_fraction = position_fraction = math.nan
        if self._rate_limit:
            moved = np.abs(position[1:] - before[1:])
            on = moved >= 0.99 * self._rate_limit * self._cfg.dt_s
            rate_fraction = float(np.count_nonzero(on) / position.size)
        if self._position_limits:
            lo, hi = self._position_limits
            tol = 1e-3 * (hi - lo)
            on = (position <= lo + tol) | (position >= hi - tol)
            position_fraction = float(np.count_nonzero(on) / position.size)
        return rate_fraction, position_fraction

    # -- steady state ------------------------------------------------------------------------
    def steady_n_alpha(self) -> tuple[float, str]:
        """Steady-state n/alpha at constant speed (MIL-F-8785C 6.2), from JSBSim pull-up trims.

        JSBSim's ``tPullup`` trim (``simulation/do_simple_trim`` = 3) at load factors
        ``ic/targetNlf`` 1.05 and 1.1, at the plant's speed and altitude; n/alpha is the
        least-squares slope of ``accelerations/Nz`` (load factor at the c.g.) on
        ``aero/alpha-rad`` through these and the level trim. Used by
        :func:`bench.score.n_alpha.plant_n_alpha`, which caches it.

        Returns
        -------
        tuple of (float, str)
            n/alpha in g/rad, and how it was obtained.
        """
        import jsbsim

        cfg = self._cfg
        points = []
        with _session(cfg) as fdm:
            points.append((fdm["aero/alpha-rad"], fdm["accelerations/Nz"]))
            for nlf in _PULLUP_NLF:
                fdm["ic/targetNlf"] = nlf
                try:
                    with _quiet():
                        fdm["simulation/do_simple_trim"] = 3  # JSBSim tPullup
                except jsbsim.BaseError as exc:
                    raise PlantError(f"plant: JSBSim cannot trim a {nlf:g} g pull-up of "
                                     f"aircraft {cfg.aircraft!r} ({exc})") from None
                points.append((fdm["aero/alpha-rad"], fdm["accelerations/Nz"]))
        alpha, nz = (np.array(v) for v in zip(*points, strict=True))
        d_alpha, d_nz = alpha - alpha[0], nz - nz[0]
        value = float(d_alpha @ d_nz / (d_alpha @ d_alpha))
        return value, (f"JSBSim steady pull-up trims at {', '.join(f'{n:g}' for n in _PULLUP_NLF)}"
                       " g: slope of accelerations/Nz (c.g.) on alpha from the level trim")

    # -- frequency domain --------------------------------------------------------------------
    @property
    def linearity_deviation(self) -> float | None:
        """max |H(A) - H(A/2)| / |H(A/2)| over the last measured grid (None before)."""
        return self.response_info.get("linearity_deviation")

    def frequency_response(self, omega_rad_s: np.ndarray) -> np.ndarray:
        """Measured small-signal response output/input at ``omega_rad_s`` (cached on disk).

        Method: a transient experiment, not sine dwells. From trim, a log chirp of amplitude
        ``fr_amplitude`` (Tukey-tapered, over ``[omega_min / 2, 2 omega_max]``, at least 120 s
        and two periods of its lowest frequency) is applied at every integration step, then the
        input is held at trim until the perturbation has decayed (checked every 30 s: the last
        30 s below 1e-4 of its peak; at most 1800 s). The perturbation is the output minus that
        of an unexcited run started from the same trim, which removes trim drift. Then
        ``H(w) = Y(w) / U(w)`` with ``Y`` the Fourier sum of the output samples and ``U`` the
        exact transform of the held input staircase, so ``H`` is the continuous-time response
        (the integration step's own hold is divided out) at any ``omega``. Sine dwells are not
        used because the F-16's phugoid (0.055 rad/s, zeta ~0.2, time constant ~85 s) would need
        ~600 s of settling at each frequency; short dwells carry ~1.5% error at 0.2 rad/s.

        Linearity: the experiment is repeated at half the amplitude; ``linearity_deviation`` is
        the largest relative change. The amplitude is small (2e-4 stick by default) because the
        F-16's aerodynamic tables are piecewise linear: a chirp large enough to move the elevator
        across its 0-rad breakpoint changes the gain by ~2-4%.

        JSBSim's ``FGLinearization`` would be quicker, but it linearises the airframe only and
        leaves the flight-control system's dynamics out, so it is not the closed-loop truth.

        The result is cached under ``$LOES_BENCH_CACHE`` (default ``~/.cache/loes-bench``),
        keyed by a hash of :meth:`describe`, the grid and the method version.
        """
        omega = np.asarray(omega_rad_s, dtype=float)
        if omega.ndim != 1 or omega.size == 0 or not np.isfinite(omega).all() or (omega <= 0).any():
            raise PlantError(f"omega_rad_s must be a non-empty 1-D array of positive frequencies, "
                             f"got {omega_rad_s!r}")
        nyquist = math.pi / self._cfg.dt_s
        if omega.max() > 0.25 * nyquist:
            raise PlantError(f"omega_rad_s up to {omega.max():g} rad/s is above a quarter of the "
                             f"integration Nyquist frequency {nyquist:g} rad/s; raise sim_rate_hz")
        key = self._hash(_FR_METHOD, omega.tolist())
        path = _cache_dir() / f"jsbsim-fr-{key[:24]}.npz"
        if path.is_file():
            with np.load(path) as data:
                response = data["response"]
                self.response_info = json.loads(str(data["info"]))
            self.response_info["cached"] = True
            self._check_small_signal(self.response_info)  # caches from before the check too
            return response
        start = time.perf_counter()
        response, half, info = self._measure(omega)
        per_omega = np.abs(response - half) / np.abs(half)
        info.update(linearity_deviation=float(per_omega.max()),
                    linearity_deviation_per_omega=per_omega.tolist(),
                    elapsed_s=time.perf_counter() - start, cached=False)
        self.response_info = info
        self._check_small_signal(info)
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".npz", delete=False) as out:
            np.savez(out, omega=omega, response=response, info=json.dumps(info))
        os.replace(out.name, path)
        return response

    def _check_small_signal(self, info: dict) -> None:
        """A response that changes with the chirp amplitude by more than LINEARITY_LIMIT is not
        a small-signal response: no truth from it."""
        deviation = info.get("linearity_deviation")
        if deviation is not None and deviation <= LINEARITY_LIMIT:
            return
        excursion, peak = info.get("trim_run_excursion"), info.get("perturbation_peak")
        if excursion is not None and peak is not None and excursion > 10.0 * peak:
            cause = (f"the unexcited trim run's output strays up to {excursion:.3g}, far more "
                     f"than the chirp's response in its first minute ({peak:.3g}), in the "
                     f"{info['chirp_s'] + info['tail_s']:.0f} s experiment: the aircraft does "
                     "not hold this trim; choose another flight condition")
        else:
            cause = ("the response depends on the amplitude (a nonlinearity: a table "
                     "breakpoint, a limit); lower plant.fr_amplitude or choose another "
                     "flight condition")
        raise PlantError(
            f"plant: the frequency response of {self._cfg.aircraft!r} at "
            f"{self._cfg.condition_text()} is not a small-signal response: it changes by "
            f"{deviation if deviation is not None else math.nan:.0%} between chirp amplitudes "
            f"{self._cfg.fr_amplitude:g} and {0.5 * self._cfg.fr_amplitude:g} (limit "
            f"{LINEARITY_LIMIT:.0%}); {cause}")

    def _measure(self, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
        cfg = self._cfg
        dt = cfg.dt_s
        w_lo = 0.5 * omega.min()
        w_hi = min(2.0 * omega.max(), 0.25 * math.pi / dt)
        w_hi = max(w_hi, 1.01 * w_lo)
        chirp_s = min(max(120.0, 2 * 2 * math.pi / w_lo), 1800.0)
        chirp = _log_chirp(w_lo, w_hi, chirp_s, dt)
        amplitudes = (0.0, cfg.fr_amplitude, 0.5 * cfg.fr_amplitude)
        chunk = round(30.0 / dt)
        with contextlib.ExitStack() as stack:
            runs = [_Stepper(stack.enter_context(_session(cfg)), cfg) for _ in amplitudes]
            for r in runs:
                self._retrim_check(r.fdm)
            outs = [r.advance(a * chirp) for r, a in zip(runs, amplitudes, strict=True)]
            tail, settled = 0, False
            while not settled and tail * dt < 1800.0:
                outs = [np.concatenate([o, r.advance(np.zeros(chunk))])
                        for o, r in zip(outs, runs, strict=True)]
                tail += chunk
                perturbation = outs[1] - outs[0]
                settled = (np.abs(perturbation[-chunk:]).max()
                           <= 1e-4 * np.abs(perturbation).max())
        if not settled:
            raise PlantError(f"plant: the response of {cfg.aircraft!r} at {cfg.condition_text()} "
                             "did not settle within 1800 s (an unstable or undamped mode); "
                             "no frequency response measured")
        u = np.concatenate([chirp, np.zeros(tail)])
        hold = _dft(u, omega, dt) * _fundamental_zoh(omega, dt)
        responses = []
        for amplitude, out in zip(amplitudes[1:], outs[1:], strict=True):
            # out[k] = y(k dt) for k = 0..len(u); out[0] is trim for every run.
            y_transform = _dft(out - outs[0], omega, dt) * dt
            responses.append(y_transform / (amplitude * hold))  # the stepper applied the sign
        info = {"amplitude": cfg.fr_amplitude, "chirp_s": float(chirp_s),
                "trim_run_excursion": float(np.abs(outs[0] - outs[0][0]).max()),
                # the chirp's response over its first minute, before any departure grows
                "perturbation_peak": float(np.abs(outs[1] - outs[0])[:round(60.0 / dt)].max()),
                "tail_s": tail * dt, "chirp_band_rad_s": [float(w_lo), float(w_hi)],
                "dt_s": dt, "method": _FR_METHOD}
        return responses[0], responses[1], info


def _log_chirp(w_lo: float, w_hi: float, duration_s: float, dt: float) -> np.ndarray:
    """Unit log chirp from w_lo to w_hi rad/s, 10% Tukey taper (5% each end)."""
    n = round(duration_s / dt)
    t = (np.arange(n) + 0.5) * dt
    rate = math.log(w_hi / w_lo) / duration_s
    phase = w_lo * np.expm1(rate * t) / rate
    taper = np.ones(n)
    m = max(1, n // 20)
    ramp = 0.5 - 0.5 * np.cos(np.pi * np.arange(m) / m)
    taper[:m], taper[-m:] = ramp, ramp[::-1]
    return taper * np.sin(phase)


def _unit_3211(time_s: np.ndarray, start_s: float, pulse_s: float) -> np.ndarray:
    """+1 for 3 pulses, -1 for 2, +1 for 1, -1 for 1, from ``start_s`` (a unit 3-2-1-1)."""
    edges = start_s + pulse_s * np.array([0.0, 3.0, 5.0, 6.0, 7.0])
    levels = np.array([0.0, 1.0, -1.0, 1.0, -1.0, 0.0])
    return levels[np.searchsorted(edges, time_s, side="right")]


class _Stepper:
    """One trimmed FDM driven one integration step per input value (used by the FR measurement).

    ``advance(u)`` applies ``input_sign * u[k]`` (bench units) over step k and returns the
    output after each step; the first call also returns the trim output in front.
    """

    def __init__(self, fdm, cfg: _Config) -> None:
        manager = fdm.get_property_manager()
        self.fdm = fdm
        self._sign = cfg.input_sign
        self._command = manager.get_node(cfg.input_property)
        self._output = manager.get_node(cfg.output_property)
        self._trim_command = self._command.get_double_value()
        self._started = False

    def advance(self, u: np.ndarray) -> np.ndarray:
        out = np.empty(u.size + (0 if self._started else 1))
        i = 0
        if not self._started:
            out[0], i, self._started = self._output.get_double_value(), 1, True
        run, command, output = self.fdm.run, self._command, self._output
        base, sign = self._trim_command, self._sign
        for k, value in enumerate(u):
            command.set_double_value(base + sign * value)
            run()
            out[i + k] = output.get_double_value()
        return out


def build(table: dict, base_dir: Path, rate_hz: float) -> JsbsimPlant:
    """Build a trimmed JSBSim plant for a record sampled at ``rate_hz``.

    Raises
    ------
    PlantError
        One line: a bad table (first problem of :func:`validate`), an unknown aircraft, a
        property not in the model's catalogue (with close matches), or a trim failure naming
        the flight condition.

    Example
    -------
    >>> plant = build({"kind": "jsbsim", "aircraft": "f16", "altitude_ft": 20000.0,
    ...                "airspeed_kcas": 300.0}, Path("."), rate_hz=32.0)
    >>> round(plant.flight_condition.mach, 3)
    0.651
    """
    import jsbsim

    cfg = _resolve(table, Path(base_dir), rate_hz)
    with _session(cfg, trim=False) as fdm:
        _check_properties(cfg, _catalogue(fdm))
    start = time.perf_counter()
    with _session(cfg) as fdm:
        trim_seconds = time.perf_counter() - start
        trim = _Trim({p: fdm[p] for p in _TRIM_RECORD})
        fc = FlightCondition(altitude_m=cfg.altitude_ft * _FT, mach=fdm["velocities/mach"],
                             airspeed_m_s=fdm["velocities/vt-fps"] * _FT,
                             category=cfg.category, aircraft_class=cfg.aircraft_class,
                             description=cfg.description)
    rate_limit, limits = _actuator_limits(cfg)
    return JsbsimPlant(cfg, trim, fc, jsbsim.__version__, rate_limit, limits,
                       trim_seconds)


def benchmark(seconds: float = 30.0, table: dict | None = None, rate_hz: float = 32.0) -> dict:
    """Simulated seconds per wall second of :meth:`JsbsimPlant.simulate` beside a bare loop.

    Each of five rounds times ``simulate()`` on a ``seconds``-long 3-2-1-1 record (including the
    reset and re-trim it does), the re-trim alone, and a bare ``fdm.run()`` loop of the same
    number of integration steps on the plant's trimmed FDM; the best round of each is kept.

    Returns
    -------
    dict
        ``simulate_sim_s_per_wall_s``, ``bare_sim_s_per_wall_s``, ``ratio`` (simulate / bare),
        ``ratio_excluding_setup`` (re-trim left out), ``setup_s`` (the re-trim) and the settings.
    """
    plant = build(table or _REFERENCE_TABLE, Path("."), rate_hz)
    cfg = plant._cfg
    n = round(seconds * rate_hz) + 1
    time_s = np.arange(n) / rate_hz
    inputs = 0.002 * _unit_3211(time_s, start_s=1.0, pulse_s=1.0)
    best_sim = best_bare = best_setup = math.inf
    for _ in range(5):
        start = time.perf_counter()
        plant.simulate(time_s, inputs)
        best_sim = min(best_sim, time.perf_counter() - start)
        with _quiet() as log:
            start = time.perf_counter()
            fdm = plant._reusable_model(log).trim(log)
            best_setup = min(best_setup, time.perf_counter() - start)
            run = fdm.run
            start = time.perf_counter()
            for _ in range((n - 1) * cfg.steps_per_sample):
                run()
            best_bare = min(best_bare, time.perf_counter() - start)
    simulated = (n - 1) / rate_hz
    return {"seconds": simulated, "rate_hz": rate_hz,
            "effective_sim_rate_hz": cfg.steps_per_sample * rate_hz,
            "simulate_sim_s_per_wall_s": simulated / best_sim,
            "bare_sim_s_per_wall_s": simulated / best_bare,
            "ratio": best_bare / best_sim,
            "ratio_excluding_setup": best_bare / max(best_sim - best_setup, 1e-12),
            "setup_s": best_setup}
