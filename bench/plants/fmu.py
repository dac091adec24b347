"""The ``kind = "fmu"`` plant: any FMI 2.0 FMU (Co-Simulation or Model Exchange) through FMPy.

Input convention. ``inputs[k]`` is held from ``time_s[k]`` to ``time_s[k+1]`` (the bench's
zero-order hold). FMPy receives it as a piecewise-constant table with a repeated time stamp
at every change, ``(t0, u0), (t1, u0), (t1, u1), (t2, u1), ...``, so every jump is an input
event exactly on its sample instant (samples where the input does not change are left out):
in Co-Simulation no communication step straddles a jump (``step_s`` must divide the sample
time), in Model Exchange CVode is stopped and re-initialised at each jump.
``outputs[k]`` is the FMU output at ``time_s[k]``, before ``inputs[k]`` has acted.

Keys of the ``[plant]`` table (paths relative to the scenario file)::

    kind = "fmu"
    path = "../build/fmu/pitch_fbw.fmu"   # python -m bench.tools.fmu_build makes this one
    input = "stick"                    # FMU input variable
    output = "q"                       # FMU output variable
    start_values = { b_q = 1.0 }       # parameters / start values set before initialisation
    step_s = 0.03125                   # communication step; default 1 / record.rate_hz;
                                       # must divide 1 / record.rate_hz
    fmi_type = "CoSimulation"          # or "ModelExchange" (CVode, output at every step_s)
    reference = "../models/fmu/pitch_fbw/heavy_damping.toml"   # optional linear model (truth)
    channels = ["nz", "alpha", "de"]   # optional extra outputs recorded in Simulation.channels
    gust_input = "w_g"                 # optional FMU input taking the vertical gust (m/s, up)
    small_signal_amplitude = 0.01      # input pulse height used when truth is measured
    [plant.flight_condition]           # optional: altitude_m, mach, airspeed_m_s,
    category = "A"                     #   n_alpha_g_per_rad, category, description

Truth (``frequency_response``). With ``reference`` the response is that of the file's linear
model, ``(C (sI - A)^-1 B + D) exp(-s delay_s)`` (or ``num/den``), which must be the model of
the same parameter values: the file lists them under ``[parameters]``. If a parameter after
``start_values`` differs from them (or ``start_values`` moves a state off the FMU's rest
value), the reference is *not* used: the plant warns (``UserWarning``) and falls back to
measured truth, and ``describe()["truth_source"]`` says ``"measured"`` with the
mismatching names. Measured truth is the Fourier transform of the noise-free response to a
short input pulse (height ``small_signal_amplitude``, minus the zero-input response) on a
fine step, cached on the plant; it needs a plant whose pulse response decays within 60 s.
``Simulation.info`` holds ``rate_limit_fraction`` / ``position_limit_fraction`` (share
of samples with the output ``on_rate_limit`` / ``on_position_limit`` above 0.5) when the FMU
has those outputs.

Turbulence. With ``gust_input`` the plant has a gust path: ``simulate(..., gust_m_s=w)`` or
``simulate(..., turbulence=Turbulence(severity, seed))`` (``bench.plants.base``) feeds the
vertical gust to that variable, held over each sample interval with the same repeated time
stamps as the stick. The Dryden spectrum comes from ``[plant.flight_condition]``
(``altitude_m``, ``airspeed_m_s``), which should be the airspeed the FMU itself uses (the shipped
``pitch_fbw`` turns ``w_g`` into the angle of attack ``w_g / airspeed_m_s`` with its own
parameter). The warm-up before the record lasts at least until the reference model's slowest mode
has decayed (``bench.turbulence.warmup_s``), when the plant has a usable reference.

How to point the bench at your own FMU. Export an FMI 2.0 FMU with a binary for this platform
(``fmpy info my.fmu`` lists its platforms and variables; FMI 3.0 and FMI 1.0 are not
supported). Put ``kind = "fmu"``, ``path`` (relative to the scenario file), the stick or
elevator input variable as ``input`` and the pitch-rate output as ``output`` in the scenario's
``[plant]`` table; set parameters with ``start_values`` and the flying-qualities condition in
``[plant.flight_condition]``. Co-Simulation is used when the FMU offers it; choose ``step_s``
to divide the record's sample time (the FMU then sees a constant input over each step). The
model must start at rest (trim) with zero input, since the bench measures perturbations.
Without a ``reference`` the truth is measured by simulation, so a plant with a slow or
unstable mode (phugoid, spiral) needs a reference linear model: write a TOML file with
``[state_space]`` ``A``, ``B``, ``C``, ``D`` (or ``[transfer_function]`` ``num``, ``den``),
``delay_s`` and the ``[parameters]`` it holds for. ``loes-bench validate`` checks every key and
variable name against the FMU before anything runs.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import math
import shutil
import sys
import tempfile
import time
import tomllib
import warnings
import weakref
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bench.checks import did_you_mean, flight_condition_problems, is_number, unknown_key_rule
from bench.errors import PlantError
from bench.plants.base import FlightCondition, Simulation
from bench.turbulence import Turbulence, gust_drive

__all__ = ["validate", "build", "benchmark", "FmuPlant", "ReferenceModel", "load_reference",
           "DESCRIPTION", "KEYS", "PATH_KEYS", "CHANNELS", "GUST_KEYS"]

KIND = "fmu"
# plant-kind declarations (bench.plants)
DESCRIPTION = "an FMI 2.0 FMU (Co-Simulation or Model Exchange) through FMPy"
KEYS = (
    "kind", "path", "input", "output", "start_values", "step_s", "fmi_type", "reference",
    "flight_condition", "channels", "small_signal_amplitude", "model", "gust_input",
)
PATH_KEYS = ("path", "reference")
GUST_KEYS = ("gust_input",)
CHANNELS = {"nz": "nz", "alpha": "alpha"}  # FMU output variables, when listed in channels
OUTPUT_CHANNELS = {"nz": "nz"}  # [plant] outputs = ["q", "nz"]: the FMU's nz output (c.g.)
SMALL_SIGNAL_AMPLITUDE = 0.01  # = _DEFAULT_AMPLITUDE, the pulse of measured truth
_FMI_TYPES = ("CoSimulation", "ModelExchange")
_LIMIT_OUTPUTS = {"on_rate_limit": "rate_limit_fraction",
                  "on_position_limit": "position_limit_fraction"}
_ME_RELATIVE_TOLERANCE = 1e-8
_MEASURE_DURATION_S = 60.0
_MEASURE_STEP_S = 0.002
_MEASURE_PULSE_S = 0.05
_DEFAULT_AMPLITUDE = 0.01
_PARAMETER_RTOL = 1e-9


# ----------------------------------------------------------------------------- reference model


@dataclass(frozen=True)
class ReferenceModel:
    """Small-signal linear model ``(C (sI - A)^-1 B + D) exp(-s delay_s)`` of a plant.

    ``parameters`` are the FMU parameter values the model was made for.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    delay_s: float
    parameters: dict[str, float]
    input: str | None = None
    output: str | None = None

    def frequency_response(self, omega_rad_s: np.ndarray) -> np.ndarray:
        """Complex response output/input at ``omega_rad_s``."""
        omega = np.asarray(omega_rad_s, dtype=float)
        n = self.A.shape[0]
        eye = np.eye(n)
        h = np.array([
            (self.C @ np.linalg.solve(1j * w * eye - self.A, self.B) + self.D)[0, 0]
            for w in omega.ravel()
        ])
        return (h * np.exp(-1j * omega.ravel() * self.delay_s)).reshape(omega.shape)


def _matrix(data: Any, name: str, shape: tuple[int | None, int | None]) -> np.ndarray:
    try:
        m = np.array(data, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a table of numbers") from exc
    if m.ndim != 2 or any(
        want is not None and got != want for got, want in zip(m.shape, shape, strict=True)
    ):
        raise ValueError(f"{name} must have shape {shape}, got {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{name} must be finite")
    return m


def load_reference(path: Path) -> ReferenceModel:
    """Read a reference linear model file (TOML, see the module docstring).

    Raises ``ValueError`` naming the field that is wrong, ``OSError`` if unreadable.
    """
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    delay_s = data.get("delay_s", 0.0)
    if not isinstance(delay_s, int | float) or delay_s < 0:
        raise ValueError(f"delay_s must be a number >= 0, got {delay_s!r}")
    if "state_space" in data:
        ss = data["state_space"]
        a = _matrix(ss.get("A"), "state_space.A", (None, None))
        n = a.shape[0]
        if a.shape != (n, n):
            raise ValueError(f"state_space.A must be square, got {a.shape}")
        b = _matrix(ss.get("B"), "state_space.B", (n, 1))
        c = _matrix(ss.get("C"), "state_space.C", (1, n))
        d = _matrix(ss.get("D", [[0.0]]), "state_space.D", (1, 1))
    elif "transfer_function" in data:
        from scipy.signal import tf2ss

        tf = data["transfer_function"]
        num = np.atleast_1d(np.array(tf.get("num"), dtype=float))
        den = np.atleast_1d(np.array(tf.get("den"), dtype=float))
        if den.size < 1 or den[0] == 0 or num.size > den.size:
            raise ValueError("transfer_function must be proper with den[0] != 0")
        a, b, c, d = tf2ss(num, den)
    else:
        raise ValueError("needs a [state_space] (A, B, C, D) or [transfer_function] (num, den)")
    parameters = data.get("parameters", {})
    if not isinstance(parameters, dict) or not all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in parameters.values()
    ):
        raise ValueError("[parameters] must map FMU parameter names to numbers")
    return ReferenceModel(
        A=a, B=b, C=c, D=d, delay_s=float(delay_s),
        parameters={k: float(v) for k, v in parameters.items()},
        input=data.get("input"), output=data.get("output"),
    )


# ----------------------------------------------------------------------------- validation


BUILD_COMMAND = "python -m bench.tools.fmu_build"


def _build_if_shipped(path: Path) -> None:
    """Build the shipped ``pitch_fbw`` FMU when ``path`` is its build output and it is missing;
    raises ValueError naming the one command that builds it when the build fails."""
    from bench.tools import fmu_build

    if path.is_file() or path.resolve() != Path(fmu_build.DEFAULT_OUT).resolve():
        return
    try:
        fmu_build.build_fmu()
    except (PlantError, OSError) as exc:
        raise ValueError(f"file not found, and building it failed ({exc}); build it with "
                         f"`{BUILD_COMMAND}`") from None


def _read_fmu(path: Path) -> tuple[Any, list[str]]:
    """Model description and supported platforms of ``path``; raises ValueError with the rule."""
    from fmpy import read_model_description, supported_platforms

    if not path.is_file():
        raise ValueError("file not found")
    if not zipfile.is_zipfile(path):
        raise ValueError("not an FMU (not a zip archive)")
    with zipfile.ZipFile(path) as zf:
        if "modelDescription.xml" not in zf.namelist():
            raise ValueError("not an FMU (no modelDescription.xml)")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises bare Exception / lxml errors for a broken XML
        raise ValueError(f"unreadable modelDescription.xml: {exc}") from exc
    return md, supported_platforms(str(path))


def _variable_problems(table: dict, md: Any) -> list[tuple[str, str]]:
    variables = {v.name: v for v in md.modelVariables}
    names = list(variables)
    problems: list[tuple[str, str]] = []

    def unknown(key: str, name: str, preferred: list[str] | None = None) -> None:
        hint = did_you_mean(name, preferred or []) or did_you_mean(name, names)
        problems.append((key, f"unknown FMU variable {name!r}{hint}"))

    name = table.get("input")
    if isinstance(name, str):
        if name not in variables:
            unknown("input", name, [n for n, v in variables.items() if v.causality == "input"])
        elif variables[name].causality != "input":
            problems.append(("input", f"FMU variable {name!r} is not an input "
                                      f"(causality={variables[name].causality!r})"))
        elif variables[name].type != "Real":
            problems.append(
                ("input", f"FMU input {name!r} must be Real, is {variables[name].type}")
            )
    name = table.get("gust_input")
    if isinstance(name, str):
        if name not in variables:
            unknown("gust_input", name,
                    [n for n, v in variables.items() if v.causality == "input"])
        elif variables[name].causality != "input":
            problems.append(("gust_input", f"FMU variable {name!r} is not an input "
                                           f"(causality={variables[name].causality!r})"))
        elif variables[name].type != "Real":
            problems.append(("gust_input",
                             f"FMU input {name!r} must be Real, is {variables[name].type}"))
        elif name == table.get("input"):
            problems.append(("gust_input", f"{name!r} is already the plant's input"))
    name = table.get("output")
    channels = table.get("channels", [])
    for key, wanted in [("output", [name]), ("channels", channels if isinstance(channels, list)
                                                         else [])]:
        for n in wanted:
            if not isinstance(n, str):
                continue
            if n not in variables:
                unknown(key, n, [m for m, v in variables.items() if v.causality == "output"])
            elif variables[n].type != "Real":
                problems.append((key, f"FMU variable {n!r} must be Real, is {variables[n].type}"))
    start_values = table.get("start_values", {})
    if isinstance(start_values, dict):
        for n, value in start_values.items():
            if n not in variables:
                unknown(f"start_values.{n}", n,
                        [m for m, v in variables.items() if v.causality == "parameter"])
                continue
            v = variables[n]
            if v.causality == "input" or not (v.causality == "parameter"
                                              or v.initial in ("exact", "approx")):
                problems.append((f"start_values.{n}", f"FMU variable {n!r} has no settable start "
                                 f"value (causality={v.causality!r}, initial={v.initial!r})"))
            elif not is_number(value):
                problems.append((f"start_values.{n}", f"must be a finite number, got {value!r}"))
    fmi_type = table.get("fmi_type", "CoSimulation")
    if fmi_type in _FMI_TYPES:
        interface = md.coSimulation if fmi_type == "CoSimulation" else md.modelExchange
        if interface is None:
            problems.append(("fmi_type", f"the FMU does not support {fmi_type}"))
    return problems


def _reference_problems(table: dict, base_dir: Path) -> list[tuple[str, str]]:
    ref = table.get("reference")
    if ref is None:
        return []
    if not isinstance(ref, str):
        return [("reference", f"must be a path string, got {ref!r}")]
    path = base_dir / ref
    try:
        model = load_reference(path)
    except FileNotFoundError:
        return [("reference", f"file not found: {path}")]
    except (OSError, ValueError, tomllib.TOMLDecodeError) as exc:
        return [("reference", f"{path}: {exc}")]
    problems = []
    for key in ("input", "output"):
        named = getattr(model, key)
        if named is not None and isinstance(table.get(key), str) and named != table[key]:
            problems.append(("reference", f"{path} is the model of {key} {named!r}, "
                                          f"not {table[key]!r}"))
    return problems


def _problems(table: dict, base_dir: Path) -> list[tuple[str, str]]:
    """Every (key, rule) broken by ``table``; the FMU is opened when ``path`` is usable."""
    problems: list[tuple[str, str]] = []
    for key in table:
        if key not in KEYS:
            problems.append((key, unknown_key_rule(key, KEYS)))
    if table.get("kind", KIND) != KIND:
        problems.append(("kind", f"must be {KIND!r}, got {table.get('kind')!r}"))
    for key in ("path", "input", "output"):
        if key not in table:
            problems.append((key, "required"))
        elif not isinstance(table[key], str) or not table[key]:
            problems.append((key, f"must be a non-empty string, got {table[key]!r}"))
    if "gust_input" in table and (not isinstance(table["gust_input"], str)
                                  or not table["gust_input"]):
        problems.append(("gust_input", f"must be a non-empty string, got {table['gust_input']!r}"))
    if not isinstance(table.get("start_values", {}), dict):
        problems.append(("start_values", "must be a table of name = value"))
    step_s = table.get("step_s")
    if step_s is not None and (not is_number(step_s) or step_s <= 0):
        problems.append(("step_s", f"must be a positive number, got {step_s!r}"))
    if table.get("fmi_type", "CoSimulation") not in _FMI_TYPES:
        problems.append(("fmi_type", f"must be 'CoSimulation' or 'ModelExchange', "
                                     f"got {table.get('fmi_type')!r}"))
    channels = table.get("channels", [])
    if not isinstance(channels, list) or not all(isinstance(c, str) for c in channels):
        problems.append(("channels", f"must be a list of FMU variable names, got {channels!r}"))
    amplitude = table.get("small_signal_amplitude", _DEFAULT_AMPLITUDE)
    if not is_number(amplitude) or amplitude <= 0:
        problems.append(("small_signal_amplitude", f"must be a positive number, got {amplitude!r}"))
    if "flight_condition" in table:
        problems += flight_condition_problems(table["flight_condition"])
    problems += _reference_problems(table, base_dir)
    if isinstance(table.get("path"), str) and table["path"]:
        path = base_dir / table["path"]
        try:
            _build_if_shipped(path)
            md, platforms = _read_fmu(path)
        except (OSError, ValueError) as exc:  # OSError: a name too long for the file system
            problems.append(("path", f"{path}: {exc}"))
        else:
            from fmpy import platform

            if md.fmiVersion != "2.0":
                problems.append(("path", f"{path}: FMI {md.fmiVersion} is not supported "
                                         "(FMI 2.0 only)"))
            elif platform not in platforms:
                problems.append(("path", f"{path}: no binary for this platform ({platform}); "
                                         f"the FMU has {', '.join(platforms) or 'none'}"))
            problems += _variable_problems(table, md)
    return problems


def validate(table: dict, where: str, base_dir: Path) -> list[str]:
    """Every problem of an ``fmu`` plant table, as one-line ``"WHERE: plant.KEY: rule"`` strings.

    Parameters
    ----------
    table : dict
        The scenario's ``[plant]`` table.
    where : str
        Prefix naming the scenario file.
    base_dir : pathlib.Path
        Folder that relative paths are resolved against (the scenario file's).

    Returns
    -------
    list of str
        Empty when the table can be built.

    Example
    -------
    >>> validate({"kind": "fmu", "path": "none.fmu", "input": "u", "output": "y"}, "x.toml",
    ...          Path("."))  # doctest: +ELLIPSIS
    ['x.toml: plant.path: none.fmu: file not found']
    """
    return [f"{where}: plant.{key}: {rule}" for key, rule in _problems(table, Path(base_dir))]


# ----------------------------------------------------------------------------- the plant


def build(table: dict, base_dir: Path, rate_hz: float) -> FmuPlant:
    """Build an :class:`FmuPlant` from a ``[plant]`` table; raises ``PlantError`` (one line).

    ``rate_hz`` is the record's sample rate: ``step_s`` defaults to ``1 / rate_hz`` and must
    divide it.
    """
    base_dir = Path(base_dir)
    path = base_dir / table["path"] if isinstance(table.get("path"), str) else None
    problems = _problems(table, base_dir)
    if problems:
        key, rule = problems[0]
        raise PlantError(f"{path if path is not None else 'plant'}: plant.{key}: {rule}")
    if not (is_number(rate_hz) and rate_hz > 0):
        raise PlantError(f"{path}: record.rate_hz must be a positive number, got {rate_hz!r}")
    sample_s = 1.0 / rate_hz
    step_s = float(table.get("step_s", sample_s))
    if not _divides(step_s, sample_s):
        # the input is held over each record sample, so FMU steps must tile the sample time
        finer = sample_s / math.ceil(sample_s / step_s - 1e-9)
        rates = [1.0 / (k * step_s) for k in range(1, 50)]
        near = sorted((r for r in rates if float(r).is_integer()),
                      key=lambda r: abs(r - rate_hz))[:2]
        hint = f"e.g. step_s = {finer:g}" + (
            f", or record.rate_hz = {' or '.join(f'{r:g}' for r in near)} for this step"
            if near else "")
        raise PlantError(f"{path}: plant.step_s: {step_s} s must divide the sample time "
                         f"1/rate_hz = {sample_s} s ({hint})")
    fc = dict(table.get("flight_condition", {}))
    return FmuPlant(
        path=path,
        input_name=table["input"],
        output_name=table["output"],
        start_values=dict(table.get("start_values", {})),
        step_s=step_s,
        fmi_type=table.get("fmi_type", "CoSimulation"),
        reference_path=base_dir / table["reference"] if "reference" in table else None,
        flight_condition=FlightCondition.from_table(fc),
        channels=list(table.get("channels", [])),
        small_signal_amplitude=float(table.get("small_signal_amplitude", _DEFAULT_AMPLITUDE)),
        gust_input=table.get("gust_input"),
    )


def _divides(step_s: float, interval_s: float) -> bool:
    ratio = interval_s / step_s
    return round(ratio) >= 1 and abs(ratio - round(ratio)) <= 1e-9 * ratio


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


class _Instance:
    """The extracted FMU and its one live instance; freed by ``close`` or at garbage collection.

    The FMU's log messages of status warning and worse are kept in ``messages`` (the last
    error explains a failed run) instead of being printed.
    """

    def __init__(self, path: Path, md: Any, fmi_type: str) -> None:
        import fmpy

        self.md = md
        self.fmi_type = fmi_type
        self.unzipdir = tempfile.mkdtemp(prefix="loes_fmu_")
        self.fmu = None
        self.messages: list[str] = []
        try:
            fmpy.extract(str(path), unzipdir=self.unzipdir)
        except Exception:
            self.close()
            raise

    def _log(self, component, instance_name, status, category, message) -> None:
        if status >= 1:  # fmi2Warning and worse
            self.messages.append(message.decode("utf-8", "replace").strip())
            del self.messages[:-20]

    def instance(self) -> Any:
        """The FMU instance, instantiated on first use."""
        from fmpy.simulation import instantiate_fmu

        if self.fmu is None:
            self.fmu = instantiate_fmu(self.unzipdir, self.md, self.fmi_type, logger=self._log)
        return self.fmu

    def discard_instance(self) -> None:
        if self.fmu is not None:
            with contextlib.suppress(Exception):  # an instance in error state may refuse
                self.fmu.freeInstance()
            self.fmu = None

    def close(self) -> None:
        self.discard_instance()
        shutil.rmtree(self.unzipdir, ignore_errors=True)


class FmuPlant:
    """An FMI 2.0 FMU behind the bench's Plant protocol (see the module docstring).

    The FMU is extracted once and instantiated once; between runs the instance is reset with
    ``fmi2Reset``. Use it as a context manager, or call :meth:`close`, to remove the extracted
    files at once (they are removed at garbage collection or exit otherwise).
    """

    kind = KIND

    def __init__(
        self,
        path: Path,
        input_name: str,
        output_name: str,
        start_values: dict[str, float] | None = None,
        step_s: float = 1.0 / 32.0,
        fmi_type: str = "CoSimulation",
        reference_path: Path | None = None,
        flight_condition: FlightCondition | None = None,
        channels: list[str] | None = None,
        small_signal_amplitude: float = _DEFAULT_AMPLITUDE,
        gust_input: str | None = None,
    ) -> None:
        self.path = Path(path)
        try:
            md, _ = _read_fmu(self.path)
        except ValueError as exc:
            raise PlantError(f"{self.path}: plant.path: {exc}") from None
        self._md = md
        self.input_name = input_name
        self.output_name = output_name
        self.start_values = dict(start_values or {})
        self.step_s = float(step_s)
        self.fmi_type = fmi_type
        self.flight_condition = flight_condition or FlightCondition()
        self.channels = list(channels or [])
        self.small_signal_amplitude = float(small_signal_amplitude)
        self.gust_input = gust_input
        self._sha256 = _sha256(self.path)
        outputs = {v.name for v in md.modelVariables if v.causality == "output"}
        self._idle_inputs = {v.name: float(v.start or 0.0) for v in md.modelVariables
                             if v.causality == "input" and v.type == "Real"
                             and v.name != input_name}
        self._limit_outputs = [n for n in _LIMIT_OUTPUTS if n in outputs]
        self._record = list(dict.fromkeys([output_name, *self.channels, *self._limit_outputs]))
        self.reference_path = Path(reference_path) if reference_path is not None else None
        self.reference, self.reference_mismatch = self._load_reference()
        self._measured: tuple[float, float, np.ndarray] | None = None
        try:
            self._fmu = _Instance(self.path, md, fmi_type)
        except Exception as exc:
            raise PlantError(f"{self.path}: cannot extract the FMU: {exc}") from None
        self._fresh = True
        self._finalizer = weakref.finalize(self, self._fmu.close)

    # -- lifetime

    def close(self) -> None:
        """Free the FMU instance and remove the extracted files."""
        self._finalizer()

    def __enter__(self) -> FmuPlant:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # -- reference model

    def start_values_in_effect(self) -> dict[str, float]:
        """Real start values (parameters, states) in effect: the FMU's, then ``start_values``."""
        values = {
            v.name: float(v.start)
            for v in self._md.modelVariables
            if v.type == "Real" and v.start is not None and v.causality != "input"
        }
        values.update({k: float(v) for k, v in self.start_values.items() if k in values})
        return values

    def _load_reference(self) -> tuple[ReferenceModel | None, list[str]]:
        if self.reference_path is None:
            return None, []
        try:
            model = load_reference(self.reference_path)
        except (OSError, ValueError, tomllib.TOMLDecodeError) as exc:
            raise PlantError(f"{self.reference_path}: plant.reference: {exc}") from None
        defaults = {v.name: float(v.start) for v in self._md.modelVariables
                    if v.type == "Real" and v.start is not None}
        actual = self.start_values_in_effect()
        # A reference holds for its [parameters] and for every other start value at the FMU's
        # default (the plant starts from rest); anything else, or a name the FMU lacks, is a
        # mismatch.
        mismatch = sorted(
            name for name in set(model.parameters) | set(self.start_values)
            if name not in actual or not math.isclose(
                actual[name], model.parameters.get(name, defaults.get(name, math.nan)),
                rel_tol=_PARAMETER_RTOL, abs_tol=1e-12)
        )
        if mismatch:
            warnings.warn(
                f"{self.reference_path}: made for other values of {', '.join(mismatch)} than "
                f"{self.path.name} uses; truth is measured by simulation instead",
                UserWarning, stacklevel=3,
            )
        return model, mismatch

    @property
    def truth_source(self) -> str:
        """``"reference"`` when the reference model is used for truth, else ``"measured"``."""
        return "reference" if self.reference is not None and not self.reference_mismatch \
            else "measured"

    # -- simulation

    @property
    def has_gust_path(self) -> bool:
        """True when the table names a ``gust_input``."""
        return self.gust_input is not None

    def _run(self, time_s: np.ndarray, inputs: np.ndarray, step_s: float,
             gust: np.ndarray | None = None) -> np.ndarray:
        """Raw FMPy result sampled at every communication step (structured array).

        The FMU runs in a forked child process where the platform forks (Linux): its native
        code can crash (a segmentation fault in ``fmi2DoStep``), and that must end in a clear
        error, not take the study down. The child inherits the extracted FMU and returns the
        result through a pipe (bit-identical to a run in this process; ~7 ms per run more).
        """
        import multiprocessing
        import signal

        if not _ISOLATE or multiprocessing.current_process().daemon:  # daemons may not fork
            return self._run_here(time_s, inputs, step_s, gust)

        ctx = multiprocessing.get_context("fork")
        receive, send = ctx.Pipe(duplex=False)
        child = ctx.Process(target=_run_in_child,
                            args=(self, time_s, inputs, step_s, send, gust),
                            daemon=True)
        child.start()
        send.close()
        try:
            status, payload = receive.recv()
        except EOFError:  # the child died before it could answer
            status, payload = None, None
        finally:
            receive.close()
            child.join()
        if status == "ok":
            return payload
        if status == "error":
            raise payload
        code = child.exitcode
        how = (f"signal {signal.Signals(-code).name}" if code is not None and code < 0
               else f"exit code {code}")
        raise PlantError(f"{self.path}: the FMU crashed ({how}) while simulating output "
                         f"{self.output_name!r}; its own native code failed, not the bench")

    def _run_here(self, time_s: np.ndarray, inputs: np.ndarray, step_s: float,
                  gust: np.ndarray | None = None) -> np.ndarray:
        """:meth:`_run` in this process."""
        from fmpy import simulate_fmu

        columns = {self.input_name: inputs}
        if gust is not None:
            columns[self.gust_input] = gust
        # Every other Real input is held at its start value, which is what the FMU sees
        # unset; FMPy would otherwise print a warning for it on stdout.
        for name, start in self._idle_inputs.items():
            columns.setdefault(name, np.full(time_s.size, start))
        signal = _held_signals(time_s, columns)
        self._fmu.messages.clear()
        try:
            fmu = self._fmu.instance()
            if not self._fresh:
                fmu.reset()
            self._fresh = False
            return simulate_fmu(
                self._fmu.unzipdir,
                validate=False,
                start_time=float(time_s[0]),
                stop_time=float(time_s[-1]),
                solver="CVode",
                step_size=step_s,
                relative_tolerance=_ME_RELATIVE_TOLERANCE if self.fmi_type == "ModelExchange"
                else None,
                output_interval=step_s,
                record_events=False,
                fmi_type=self.fmi_type,
                start_values=self.start_values,
                input=signal,
                output=self._record,
                model_description=self._md,
                fmu_instance=fmu,
            )
        except Exception as exc:  # FMICallException, CVode RuntimeError, fmpy's bare Exception
            self._fmu.discard_instance()
            self._fresh = True
            reason = (str(exc).splitlines() or [type(exc).__name__])[0]
            if self._fmu.messages:
                reason += f" ({self._fmu.messages[-1]})"
            raise PlantError(f"{self.path}: simulation of output {self.output_name!r} failed: "
                             f"{reason}") from None

    def simulate(self, time_s: np.ndarray, inputs: np.ndarray, *,
                 gust_m_s: np.ndarray | None = None,
                 turbulence: Turbulence | None = None) -> Simulation:
        """Noise-free response to ``inputs`` held over each sample interval, from rest.

        Parameters
        ----------
        time_s : numpy.ndarray
            Uniform sample times (at least two), the record's grid.
        inputs : numpy.ndarray
            Input value from each sample instant to the next.
        gust_m_s : numpy.ndarray, optional
            Vertical gust (m/s) for ``gust_input``, one value per sample, held like ``inputs``.
        turbulence : bench.turbulence.Turbulence, optional
            A Dryden realisation at the flight condition instead (see ``bench.plants.base``).

        Returns
        -------
        Simulation
            ``outputs[k]`` is the output at ``time_s[k]``; ``channels`` the extra outputs (and
            ``gust_m_s`` with a gust); ``info`` the fractions of samples on the actuator
            limits (and ``turbulence_warmup_s``).
        """
        time_s = np.asarray(time_s, dtype=float)
        inputs = np.asarray(inputs, dtype=float)
        if time_s.ndim != 1 or time_s.shape != inputs.shape or time_s.size < 2:
            raise ValueError("time_s and inputs must be 1-D arrays of the same length >= 2, got "
                             f"shapes {time_s.shape} and {inputs.shape}")
        if not (np.all(np.isfinite(time_s)) and np.all(np.isfinite(inputs))):
            raise ValueError("time_s and inputs must be finite")
        dt = np.diff(time_s)
        sample_s = float(np.mean(dt))
        if sample_s <= 0 or np.max(np.abs(dt - sample_s)) > 1e-9 * max(1.0, sample_s):
            raise ValueError("time_s must be increasing with a constant step")
        if not _divides(self.step_s, sample_s):
            raise PlantError(f"{self.path}: plant.step_s: {self.step_s} s must divide the sample "
                             f"time {sample_s} s")
        drive = self._gust_drive(time_s, gust_m_s, turbulence, sample_s)
        if drive is None:
            grid, stick, gust, warmup = time_s, inputs, None, 0
        else:
            gust, warmup = drive
            grid = time_s[0] + np.arange(gust.size) * sample_s if warmup else time_s
            stick = np.concatenate([np.zeros(warmup), inputs])
        result = self._run(grid, stick, self.step_s, gust)
        rows = _rows_at(result["time"], grid)
        if rows is None:
            raise PlantError(f"{self.path}: the FMU did not reach every sample instant "
                             f"(last time {result['time'][-1]} s of {grid[-1]} s)")
        rows = rows[warmup:]
        sampled = {name: np.array(result[name][rows], dtype=float) for name in self._record}
        info = {_LIMIT_OUTPUTS[n]: float(np.mean(sampled[n] > 0.5)) for n in self._limit_outputs}
        channels = {name: sampled[name] for name in self.channels}
        if gust is not None:
            channels["gust_m_s"] = gust[warmup:]
            info["turbulence_warmup_s"] = warmup * sample_s
        return Simulation(
            time_s=time_s,
            inputs=inputs,
            outputs=sampled[self.output_name],
            channels=channels,
            info=info,
        )

    def fly(self, time_s: np.ndarray, excitation: np.ndarray, pilot, *, remnant=None,
            turbulence: Turbulence | None = None) -> Simulation:
        """The FMU flown by ``pilot`` (a resolved :class:`bench.pilot.Pilot`) holding attitude,
        ``excitation`` added to its stick (``bench.pilot.flown_by``); Co-Simulation only.

        The bench steps the FMU itself (``fmi2DoStep`` in steps of ``step_s``, in this
        process): at each record instant the pilot perceives the attitude (the FMU's ``theta``
        output when it has one, else its pitch-rate output integrated by the trapezoid rule
        from rest) and its stick (pilot + ``remnant[k]`` + ``excitation[k]``) is held over the
        next interval, as is the gust of ``turbulence`` on ``gust_input``. In turbulence the
        pilot also flies the warm-up, with no excitation and no remnant.
        """
        from bench.pilot import DiscretePilot, stepped_channels

        if self.fmi_type != "CoSimulation":
            raise PlantError(f"{self.path}: plant.fmi_type: a pilot in the loop is stepped "
                             "by the bench, which needs \"CoSimulation\"")
        time_s = np.asarray(time_s, dtype=float)
        excitation = np.asarray(excitation, dtype=float)
        n = time_s.size
        sample_s = float(time_s[1] - time_s[0])
        if not _divides(self.step_s, sample_s):
            raise PlantError(f"{self.path}: plant.step_s: {self.step_s} s must divide the sample "
                             f"time {sample_s} s")
        drive = self._gust_drive(time_s, None, turbulence, sample_s)
        gust, warmup = (None, 0) if drive is None else drive
        pad = np.zeros(warmup)
        stepper = DiscretePilot(pilot, sample_s, np.concatenate([pad, excitation]),
                                None if remnant is None else np.concatenate(
                                    [pad, np.asarray(remnant, dtype=float)]))
        vrs = {v.name: v.valueReference for v in self._md.modelVariables}
        types = {v.name: v.type for v in self._md.modelVariables}
        outputs = {v.name for v in self._md.modelVariables if v.causality == "output"}
        record = list(self._record)
        has_theta = "theta" in outputs
        read = [vrs[name] for name in record] + ([vrs["theta"]] if has_theta else [])
        u_vr = [vrs[self.input_name]]
        g_vr = [vrs[self.gust_input]] if gust is not None else None
        substeps = int(round(sample_s / self.step_s))
        fmu = self._fmu.instance()
        try:
            if not self._fresh:
                fmu.reset()
            self._fresh = False
            t = float(time_s[0]) - warmup * sample_s
            fmu.setupExperiment(startTime=t)
            for name, value in self.start_values.items():
                if types.get(name) == "Real":
                    fmu.setReal([vrs[name]], [float(value)])
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            total = warmup + n
            rows = np.empty((n, len(record)))
            sticks, thetas = np.empty(n), np.empty(n)
            theta = 0.0
            q_index = record.index(self.output_name)
            previous_q = None
            for k in range(total):
                values = fmu.getReal(read)
                if has_theta:
                    theta = float(values[-1])
                elif previous_q is not None:
                    theta += 0.5 * sample_s * (previous_q + float(values[q_index]))
                previous_q = float(values[q_index])
                u = stepper.step(theta)
                if k >= warmup:
                    rows[k - warmup] = values[:len(record)]
                    sticks[k - warmup], thetas[k - warmup] = u, theta
                if k == total - 1:
                    break
                fmu.setReal(u_vr, [float(u)])
                if g_vr is not None:
                    fmu.setReal(g_vr, [float(gust[k])])
                for j in range(substeps):
                    fmu.doStep(t + (k + j / substeps) * sample_s, self.step_s)
            fmu.terminate()
        except Exception as exc:  # FMICallException and the like: one line
            self._fmu.discard_instance()
            self._fresh = True
            raise PlantError(f"{self.path}: piloted simulation of output {self.output_name!r} "
                             f"failed: {(str(exc).splitlines() or [type(exc).__name__])[0]}"
                             ) from None
        if not np.isfinite(rows).all():
            raise PlantError(f"{self.path}: the loop with the pilot diverged (non-finite "
                             f"{self.output_name!r}): lower pilot.gain")
        sampled = {name: rows[:, i].copy() for i, name in enumerate(record)}
        info = {_LIMIT_OUTPUTS[m]: float(np.mean(sampled[m] > 0.5)) for m in self._limit_outputs}
        channels = {name: sampled[name] for name in self.channels}
        if gust is not None:
            channels["gust_m_s"] = gust[warmup:]
            info["turbulence_warmup_s"] = warmup * sample_s
        channels.update(stepped_channels(pilot, excitation, remnant, sticks, thetas))
        info["pilot_gain"] = float(pilot.gain)
        return Simulation(time_s=time_s, inputs=sticks, outputs=sampled[self.output_name],
                          channels=channels, info=info)

    def _gust_drive(self, time_s, gust_m_s, turbulence, sample_s):
        """(gust over warm-up + record, warm-up samples), or None without a gust."""
        slowest = None
        if turbulence is not None and turbulence.active and self.truth_source == "reference":
            slowest = float(-np.max(np.linalg.eigvals(self.reference.A).real))
        return gust_drive(time_s, sample_s, gust_m_s, turbulence, self.flight_condition,
                          self.has_gust_path, "plant.gust_input: not given, so the plant has no "
                          "gust path", slowest, where=f"{self.path}: ")

    # -- truth

    def frequency_response(self, omega_rad_s: np.ndarray) -> np.ndarray:
        """Small-signal response output/input at ``omega_rad_s`` (reference or measured)."""
        omega = np.asarray(omega_rad_s, dtype=float)
        if self.truth_source == "reference":
            return self.reference.frequency_response(omega)
        return self._measured_response(omega)

    def _pulse_response(self) -> tuple[float, float, np.ndarray]:
        if self._measured is None:
            step = self.step_s / math.ceil(self.step_s / _MEASURE_STEP_S - 1e-9)
            n = int(round(_MEASURE_DURATION_S / step)) + 1
            time_s = np.arange(n) * step
            width = max(1, int(round(_MEASURE_PULSE_S / step)))
            pulse = np.zeros(n)
            pulse[:width] = self.small_signal_amplitude
            forced = self._run(time_s, pulse, step)[self.output_name]
            free = self._run(time_s, np.zeros(n), step)[self.output_name]
            y = np.asarray(forced, dtype=float) - np.asarray(free, dtype=float)
            if y.size != n:
                raise PlantError(f"{self.path}: the FMU did not run the pulse response")
            peak = np.max(np.abs(y))
            if peak == 0 or np.max(np.abs(y[-n // 10:])) > 1e-3 * peak:
                raise PlantError(
                    f"{self.path}: plant.reference: the pulse response of {self.output_name!r} "
                    f"does not decay within {_MEASURE_DURATION_S:g} s; give a reference model"
                )
            self._measured = (step, width * step, y)
        return self._measured

    def _measured_response(self, omega: np.ndarray) -> np.ndarray:
        # Y(jw) of the sampled response, integrated exactly as a piecewise-linear signal (the
        # transform of a hat function is step * sinc^2), divided by the pulse's transform.
        step, width_s, y = self._pulse_response()
        t = np.arange(y.size) * step
        w = omega.ravel()
        with np.errstate(invalid="ignore", divide="ignore"):
            hat = step * np.sinc(w * step / (2 * np.pi)) ** 2
            y_w = hat * (np.exp(-1j * np.outer(w, t)) @ y)
            pulse_w = np.where(w == 0, width_s, (1 - np.exp(-1j * w * width_s)) / (1j * w))
        return (y_w / (self.small_signal_amplitude * pulse_w)).reshape(omega.shape)

    def describe(self) -> dict:
        """A JSON-able description that identifies the plant."""
        out = {
            "kind": self.kind,
            "path": str(self.path),
            "sha256": self._sha256,
            "model_name": self._md.modelName,
            "guid": self._md.guid,
            "fmi_type": self.fmi_type,
            "input": self.input_name,
            "output": self.output_name,
            "start_values": dict(self.start_values),
            "step_s": self.step_s,
            "channels": list(self.channels),
            "reference": str(self.reference_path) if self.reference_path else None,
            "reference_sha256": _sha256(self.reference_path) if self.reference_path else None,
            "truth_source": self.truth_source,
            "reference_mismatch": list(self.reference_mismatch),
            "flight_condition": dataclasses.asdict(self.flight_condition),
        }
        if self.gust_input is not None:
            out["gust_input"] = self.gust_input
        return out


_ISOLATE = sys.platform.startswith("linux")


def _run_in_child(plant: FmuPlant, time_s, inputs, step_s, send, gust=None) -> None:
    """Child side of :meth:`FmuPlant._run`: one run, its result or its PlantError back."""
    import faulthandler

    faulthandler.disable()  # a crash here is the parent's to report, in one line
    try:
        send.send(("ok", plant._run_here(time_s, inputs, step_s, gust)))
    except PlantError as exc:  # its message only: what it wraps (FMPy's) may not pickle
        send.send(("error", PlantError(str(exc))))
    except BaseException as exc:  # anything else: as a PlantError, never a silent death
        send.send(("error", PlantError(f"{plant.path}: simulation failed in the FMU's process: "
                                       f"{type(exc).__name__}: {exc}")))
    finally:
        send.close()


def _held_signals(time_s: np.ndarray, columns: dict[str, np.ndarray]) -> np.ndarray:
    """FMPy input table of zero-order-held signals: a repeated time stamp wherever one changes.

    Only the instants where an input changes become input events, so a held stick costs
    neither Co-Simulation steps nor CVode restarts.
    """
    changed = np.zeros(time_s.size - 1, dtype=bool)
    for values in columns.values():
        changed |= np.diff(values) != 0
    changes = np.flatnonzero(changed) + 1
    n = 2 + 2 * changes.size
    signal = np.empty(n, dtype=[("time", float)] + [(name, float) for name in columns])
    signal["time"][0] = time_s[0]
    signal["time"][1:-1:2] = time_s[changes]
    signal["time"][2:-1:2] = time_s[changes]
    signal["time"][-1] = time_s[-1]
    for name, values in columns.items():
        signal[name][0] = values[0]
        signal[name][1:-1:2] = values[changes - 1]
        signal[name][2:-1:2] = values[changes]
        signal[name][-1] = values[-1]
    return signal


def _rows_at(times: np.ndarray, wanted: np.ndarray) -> np.ndarray | None:
    """Index of the last result row at each wanted instant, or None if one is missing."""
    tol = 1e-9 * max(1.0, float(np.max(np.abs(wanted))))
    rows = np.searchsorted(times, wanted + tol, side="right") - 1
    if np.any(rows < 0) or np.any(np.abs(times[rows] - wanted) > tol):
        return None
    return rows


def _bare_step_loop(plant: FmuPlant, time_s: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """The same Co-Simulation run as ``simulate`` without FMPy's driver: the floor to beat."""
    fmu = plant._fmu.instance()
    vrs = {v.name: v.valueReference for v in plant._md.modelVariables}
    u_vr, y_vr = [vrs[plant.input_name]], [vrs[plant.output_name]]
    h = time_s[1] - time_s[0]
    fmu.reset()
    plant._fresh = True
    fmu.setupExperiment(startTime=float(time_s[0]))
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    y = np.empty(time_s.size)
    for k, (t, u) in enumerate(zip(time_s, inputs, strict=True)):
        y[k] = fmu.getReal(y_vr)[0]
        fmu.setReal(u_vr, [float(u)])
        fmu.doStep(float(t), h)
    fmu.terminate()
    return y


def benchmark(seconds: float = 30.0, table: dict | None = None, rate_hz: float = 32.0) -> dict:
    """Simulated seconds per wall second of :meth:`FmuPlant.simulate` beside a bare step loop.

    Times the shipped ``pitch_fbw`` FMU (built if needed) unless ``table`` is given, on a
    ``seconds``-long record held for 8 samples at a time (small random steps): ``simulate()``
    in Co-Simulation and in Model Exchange, and a bare FMPy ``doStep`` loop of one step per
    sample; the best of five rounds is kept.

    Returns
    -------
    dict
        ``cs_simulate_s``, ``cs_sim_s_per_wall_s``, ``me_simulate_s``, ``me_sim_s_per_wall_s``,
        ``bare_sim_s_per_wall_s``, ``ratio`` (CS simulate / bare) and the settings.
    """
    if table is None:
        from bench.tools.fmu_build import build_fmu

        table = {"kind": KIND, "path": str(build_fmu()), "input": "stick", "output": "q"}
    n = round(seconds * rate_hz) + 1
    time_s = np.arange(n) / rate_hz
    rng = np.random.default_rng(0)
    inputs = 0.05 * np.repeat(rng.standard_normal(n // 8 + 1), 8)[:n]

    def best(run) -> float:
        run()
        times = []
        for _ in range(5):
            start = time.perf_counter()
            run()
            times.append(time.perf_counter() - start)
        return min(times)

    with build(table, Path("."), rate_hz) as cs:
        cs_s = best(lambda: cs.simulate(time_s, inputs))
        bare_s = best(lambda: _bare_step_loop(cs, time_s, inputs))
    with build(table | {"fmi_type": "ModelExchange"}, Path("."), rate_hz) as me:
        me_s = best(lambda: me.simulate(time_s, inputs))
    simulated = (n - 1) / rate_hz
    return {"seconds": simulated, "rate_hz": rate_hz,
            "cs_simulate_s": cs_s, "cs_sim_s_per_wall_s": simulated / cs_s,
            "me_simulate_s": me_s, "me_sim_s_per_wall_s": simulated / me_s,
            "bare_sim_s_per_wall_s": simulated / bare_s, "ratio": bare_s / cs_s}
