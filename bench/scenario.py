"""Scenario files: TOML -> validated, frozen specifications, one per case of the matrix.

Every problem of a file is collected before anything is raised: :class:`ScenarioError` carries
them all, one line each, naming the file, the field and the rule. Each key is declared once
(``bench.checks.Param``): the scenario's own tables in ``_SCHEMA`` below, ``[input]`` by the
input kinds (``bench.inputs``), ``[identify]`` by the case's method (``bench.identify``: the
common settings and the method's own), ``[plant]`` by the plant kind (``bench.plants``).
The README documents the keys users rely on.

Defaults resolve in one visible order: the scenario's own value, then the plant model file's
(``plant.model``), then the declared default.

Turbulence (``[turbulence] severity``): a case
whose severity is not ``"none"`` needs a plant with a gust path (``bench.plants.base``): a plant
kind that declares ``GUST_KEYS`` has one when its table gives one of them (checked here); a kind
that declares none (JSBSim flies its own turbulence model) is asked by its built plant's
``has_gust_path`` (``bench.study.prepare.check_plants``). Severity ``"none"`` is the same case as
no table: its record keys and digest leave the table out. For JSBSim plants the scenario's
``[turbulence]`` supersedes ``[plant.turbulence]``: a severity other than ``"none"`` flies that
severity with a new seed per run, and of ``[plant.turbulence]`` only ``model`` (the form of
JSBSim's filter) is used; without ``[turbulence]`` a ``[plant.turbulence]`` table is one fixed
realisation per case, as before.

Sensors and the pilot: ``[noise]`` is the output
channel's sensor and ``[noise.input]`` the recorded stick's (``bench.noise.SENSOR_PARAMS``;
``noise.input_level`` is interface v1's form of ``[noise.input] level``). A resolved case keeps
``noise.level`` and ``noise.input_level`` and only the sensor keys the file gives, so a scenario
of interface v1 keeps its digest. ``[pilot]`` (``bench.pilot.PILOT_PARAMS``) closes an attitude
loop around a tf plant with the scenario's ``[input]`` as the excitation at the stick; it enters
the record key (it shapes the record). ``[identify] reference`` (``"input"`` or
``"excitation"``, ``bench.identify.reference``) enters the digest only where it is not
``"input"``.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import hashlib
import itertools
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from bench import identify as identifiers
from bench.checks import (
    BAND,
    MAX_SAMPLES,
    MIN_SAMPLES,
    REQUIRED,
    Param,
    check_table,
    did_you_mean,
    unknown_key_message,
    with_defaults,
)
from bench.errors import PluginError, ScenarioError
from bench.identify.base import COMMON_SETTINGS, Settings
from bench.identify.reference import REFERENCE_PARAM
from bench.inputs import INPUT_KINDS
from bench.inputs import PARAMS as INPUT_PARAMS
from bench.noise import MAX_LEVEL, SENSOR_PARAMS, Sensor, sensor_from_table, sensor_problems
from bench.pilot import PILOT_PARAMS, STEPPED_KINDS, Pilot, pilot_from_table, pilot_problems
from bench.turbulence import SEVERITIES

__all__ = ["Scenario", "Case", "load", "loads", "unknown_key_message", "key_types",
           "SCHEMA_VERSION"]

SCHEMA_VERSION = 1

_NAME_RULE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
_NUM = (int, float)
_TABLES = ("plant", "input", "record", "noise", "identify", "truth", "turbulence", "pilot")
# [noise] keys besides the output sensor's: interface v1's input level and [noise.input]
_NOISE_OWN = ("input_level", "input")


def _params(*params: Param) -> dict[str, Param]:
    return {p.name: p for p in params}


# table -> key -> declaration; [identify] is the method's own (bench.identify), [input] the
# input kinds' (bench.inputs), [plant] the plant kind's (bench.plants)
_SCHEMA = {
    "": _params(
        Param("schema_version", int), Param("name", str), Param("description", str, ""),
        Param("seed", int, 0, lo=0), Param("seeds", int, 100, lo=0, lo_open=True),
        Param("plant", dict), Param("input", dict), Param("record", dict, {}),
        Param("noise", dict, {}), Param("identify", dict, {}), Param("truth", dict, {}),
        Param("turbulence", dict, {}), Param("matrix", dict, {}), Param("report", dict, {}),
        Param("pilot", dict, None), Param("verdict", dict, {})),
    "input": _params(Param("kind", str, REQUIRED, choices=tuple(INPUT_KINDS)),
                     *INPUT_PARAMS.values()),
    "record": _params(Param("rate_hz", float, 32.0, lo=0, lo_open=True),
                      Param("duration_s", float, 30.0, lo=0, lo_open=True)),
    "noise": _params(*SENSOR_PARAMS.values(), Param("input_level", float, 0.0, lo=0,
                                                             hi=MAX_LEVEL),
                     Param("input", dict, None)),
    "pilot": PILOT_PARAMS,
    "turbulence": _params(Param("severity", str, "none", "Dryden turbulence (MIL-F-8785C 3.7)",
                                choices=SEVERITIES)),
    "truth": _params(
        Param("criterion", str, "mil-std-1797a", choices=("mil-std-1797a", "values")),
        Param("band_rad_s", BAND, (0.1, 10.0)), Param("points", int, 60, lo=10, hi=2000),
        Param("values", dict, None)),
    "report": _params(Param("layout", str, "cases", choices=("cases", "table2")),
                      Param("title", str, ""), Param("paper_reference", bool, True)),
    # a criterion's Level boundaries the bench does not ship (bench.score.user_boundaries)
    "verdict": _params(Param("boundaries", str, None,
                             "TOML Level boundaries of a criterion (path relative to this file)")),
}
# what str.splitlines breaks at: a key or value the user wrote must not split a problem's line
_LINE_BREAKS = str.maketrans({c: repr(c)[1:-1] for c in "\n\r\v\f\x1c\x1d\x1e\x85\u2028\u2029"})
# the [identify] keys every case of interface v1 resolved, whatever its method (see _digest)
# (form came later: at its default "q" it leaves digests as they were)
_V1_IDENTIFY = ("method", *(p.name for p in COMMON_SETTINGS if p.name != "form"), "end_terms")


def key_types(dotted: str):
    """The declared type of a dotted scenario key (``float``, ``int``, ``str`` ...), or
    ``None`` where the key's owner (a plant kind) declares no types."""
    table, _, leaf = dotted.partition(".")
    if table == "identify":
        for ident in _loadable_identifiers():
            if leaf in ident.params:
                return ident.params[leaf].type
        return str if leaf == "method" else None
    param = _SCHEMA.get(table, {}).get(leaf)
    if table == "noise" and leaf.startswith("input."):
        param = SENSOR_PARAMS.get(leaf.removeprefix("input."))
    return param.type if param is not None else None


def _check_table(where, table_name, table) -> list[str]:
    return check_table(where, table_name, table, _SCHEMA[table_name])


def _with_defaults(table_name, table) -> dict:
    return with_defaults(_SCHEMA[table_name], table)


def _loadable_identifiers():
    for name in identifiers.REGISTRY:
        try:
            yield identifiers.info(name)
        except PluginError:
            continue


@dataclass(frozen=True)
class _IdentifyContext:
    """What the [identify] checks of a scenario's cases share: the methods its cases use."""

    params: dict  # method -> its declared settings (bench.identify.Identifier.params)
    failed: dict  # method -> why it cannot be loaded
    known: frozenset  # keys declared by some method of the scenario

    @classmethod
    def of(cls, methods) -> _IdentifyContext:
        params, failed = {}, {}
        for m in methods:
            try:
                params[m] = identifiers.info(m).params
            except PluginError as exc:
                failed[m] = str(exc)
        known = {"method", REFERENCE_PARAM.name, *(p.name for p in COMMON_SETTINGS)}
        known.update(*(p.keys() for p in params.values()))
        return cls(params=params, failed=failed, known=frozenset(known))


def _method_of(identify_table) -> object:
    if not isinstance(identify_table, dict):
        return None
    method = identify_table.get("method", identifiers.DEFAULT_METHOD)
    # a list or table is unhashable: the method's own check reports its type
    return method if isinstance(method, str) else None


def _identify_params(method, ctx: _IdentifyContext) -> dict[str, Param]:
    own = ctx.params.get(method, {p.name: p for p in COMMON_SETTINGS})
    return {"method": identifiers.method_param(), REFERENCE_PARAM.name: REFERENCE_PARAM, **own}


def _identify_problems(where, table, ctx: _IdentifyContext) -> list[str]:
    """Every problem of a case's [identify] table against its method's declared settings."""
    method = _method_of(table)
    params = _identify_params(method, ctx)
    # a method that is unknown or cannot be loaded has keys nobody can check
    known = ctx.known if method in ctx.params else ctx.known | set(table)
    problems = check_table(where, "identify", {k: v for k, v in table.items() if k in known},
                           params, known=known)
    if method in ctx.failed:
        problems.append(f"{where}: identify.method: {ctx.failed[method]}")
    if not identifiers.REGISTRY:
        problems = [f"{where}: identify.method: {identifiers.REGISTRY.none_registered()}"]
    return problems + [_unknown_setting(where, key, ctx) for key in table if key not in known]


def _unknown_setting(where, key, ctx: _IdentifyContext) -> str:
    owners = [i.name for i in _loadable_identifiers() if key in i.params]
    if owners:
        used = ", ".join(sorted(ctx.params)) or "none that loads"
        return (f"{where}: identify.{key}: a setting of {', '.join(owners)}, not of the "
                f"method of any case ({used})")
    return unknown_key_message(where, "identify", key, ctx.known)


def _identify_resolved(table, ctx: _IdentifyContext) -> dict:
    return with_defaults(_identify_params(_method_of(table), ctx), table)


def _calm_table() -> dict:
    return {"severity": "none"}


@dataclass(frozen=True)
class Case:
    """One cell of the matrix: its varied ``params`` and the resolved tables of the scenario."""

    index: int
    params: dict
    plant: dict
    input: dict
    record: dict
    noise: dict
    identify: dict
    truth: dict
    turbulence: dict = field(default_factory=_calm_table)
    pilot: dict | None = None

    @functools.cached_property
    def settings(self) -> Settings:
        """What the case's identifier receives (its declared settings)."""
        return identifiers.settings_for(self.identify["method"], self.identify)

    @functools.cached_property
    def sensors(self) -> tuple[Sensor, Sensor | None]:
        """The output channel's and the recorded stick's sensors (``bench.noise``); the stick's
        is None when it is recorded exactly."""
        output = sensor_from_table(self.noise, ignore=_NOISE_OWN)
        if "input" in self.noise:
            return output, sensor_from_table(self.noise["input"])
        level = float(self.noise["input_level"])
        return output, (Sensor(level=level) if level > 0 else None)

    @functools.cached_property
    def pilot_model(self) -> Pilot | None:
        """The pilot in the loop (``bench.pilot``), or None when the case flies open loop."""
        return None if self.pilot is None else pilot_from_table(self.pilot)

    @property
    def input_params(self) -> dict:
        """The input kind's own parameters (``bench.inputs.INPUT_KINDS``)."""
        return {k: self.input[k] for k in INPUT_KINDS[self.input["kind"]].params}

    @property
    def input_end_s(self) -> float:
        """When the input is over (``bench.inputs.InputKind.end_s``)."""
        return INPUT_KINDS[self.input["kind"]].end_s(self.input)

    @property
    def shaping_plant(self) -> dict:
        """The plant table as far as it shapes this case's records: without turbulence, the
        keys of the plant's gust path (its kind's ``GUST_KEYS``) are left out, and always
        ``flight_condition.class`` and ``n_alpha_g_per_rad`` (read by the verdicts only)."""
        return self._without_class(self.plant) if not self.calm else self._calm_plant

    @property
    def _calm_plant(self) -> dict:
        from bench import plants

        gust = plants.kind(self.plant["kind"]).gust_keys
        return self._without_class({k: v for k, v in self.plant.items() if k not in gust})

    # read by the verdicts only, never by a simulation: MIL-F-8785C 3.1.1 class, 6.2 n/alpha
    _VERDICT_ONLY = ("class", "n_alpha_g_per_rad")

    @classmethod
    def _without_class(cls, plant: dict) -> dict:
        fc = plant.get("flight_condition")
        if isinstance(fc, dict) and any(k in fc for k in cls._VERDICT_ONLY):
            return {**plant, "flight_condition": {k: v for k, v in fc.items()
                                                  if k not in cls._VERDICT_ONLY}}
        return plant

    @property
    def calm(self) -> bool:
        """No turbulence in this case (severity ``"none"``, or no ``[turbulence]`` table)."""
        return self.turbulence.get("severity", "none") == "none"

    @property
    def record_key(self) -> str:
        """Hash of what shapes the clean record (plant, the input kind and its own parameters,
        record); see ``bench.noise``. Keys an input kind does not use leave it unchanged, so
        adding an input kind or a key keeps every existing record's noise. The turbulence
        severity is left out, like the noise level: run k of a record draws the same gust
        seed at every severity (common random numbers); the gust path is in it when the case
        flies in turbulence."""
        inp = {"kind": self.input["kind"], **self.input_params}
        doc = {"plant": self.shaping_plant, "input": inp, "record": self.record}
        if self.pilot is not None:
            doc["pilot"] = self.pilot
        blob = json.dumps(doc, sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    @property
    def truth_key(self) -> str:
        """Hash of what the truth depends on: the calm plant (stick -> output, without its gust
        path) and the ``[truth]`` table; the same at every severity."""
        doc = {"plant": self._calm_plant, "truth": self.truth}
        if self.identify.get("form", "q") != "q":  # the truth is the form's (bench.forms)
            doc["form"] = self.identify["form"]
        blob = json.dumps(doc, sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    @property
    def label(self) -> str:
        return ", ".join(f"{k}={v}" for k, v in self.params.items()) or "base"


@dataclass(frozen=True)
class Scenario:
    """A validated scenario file and its cases."""

    name: str
    path: Path
    seed: int
    seeds: int
    description: str
    matrix: dict
    report: dict
    cases: tuple[Case, ...]
    digest: str
    raw: dict = field(repr=False)
    verdict: dict = field(default_factory=dict)  # {"boundaries": {"path", "content"}} or {}
    base_dir: Path = field(default=Path("."), repr=False)
    """The scenario file's folder, absolute (resolved once, at load): every relative path of
    the file (plant model, JSBSim aircraft folder, FMU, recorded input) holds from here, in
    this process and in a worker started in any other folder (``bench.study.prepare``). The
    paths stay as written in the cases: record keys and digests hash them."""

    def file_digests(self) -> dict[str, str]:
        """SHA-256 of every file the cases read besides the scenario (the plant model file, the
        plant kind's ``PATH_KEYS`` such as an FMU and its reference model, an input kind's
        file), so a resumed study can tell that one of them changed."""

        return {str(path): hashlib.sha256(path.read_bytes()).hexdigest()
                for path in self.files() if path.is_file()}

    def files(self) -> list[Path]:
        """Absolute paths of every file or folder the cases read besides the scenario: the plant
        model file, the plant kind's ``PATH_KEYS`` (an FMU, its reference model), a JSBSim
        aircraft given as a folder, an input kind's file; what a worker must be able to read
        (``bench.study.harness``)."""
        from bench import plants

        out: dict[Path, None] = {}
        for case in self.cases:
            keys = [("plant", "model"),
                    *(("plant", k) for k in plants.kind(case.plant["kind"]).path_keys),
                    *(("input", k) for k in INPUT_KINDS[case.input["kind"]].paths)]
            for table, key in keys:
                name = getattr(case, table).get(key)
                if isinstance(name, str) and name:
                    out.setdefault((self.base_dir / name).resolve())
            aircraft = case.plant.get("aircraft") if case.plant["kind"] == "jsbsim" else None
            if isinstance(aircraft, str) and (self.base_dir / aircraft).is_dir():
                out.setdefault((self.base_dir / aircraft).resolve())
        given = (self.verdict.get("boundaries") or {}).get("path")
        if given and Path(given).is_file():
            out.setdefault(Path(given))
        return list(out)


def _resolve_plant(where, base_dir, plant) -> tuple[dict, list[str]]:
    if "model" not in plant:
        return dict(plant), []
    model = plant["model"]
    if not isinstance(model, str):
        return dict(plant), [f"{where}: plant.model: must be a path string, got {model!r}"]
    path = base_dir / model
    try:
        path = path.resolve()
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        return dict(plant), [f"{where}: plant.model: no such file {str(path)!r}"]
    except tomllib.TOMLDecodeError as exc:
        return dict(plant), [f"{path}: not valid TOML ({exc})"]
    except (OSError, ValueError) as exc:  # a folder, not UTF-8, a NUL in the name ...
        return dict(plant), [f"{where}: plant.model: cannot read {str(path)!r} as TOML ({exc})"]
    if too_large := _integer_problems(str(path), data):
        return dict(plant), too_large
    merged = {**data, **{k: v for k, v in plant.items() if k != "model"}}
    if isinstance(data.get("flight_condition"), dict) and isinstance(
            plant.get("flight_condition"), dict):
        merged["flight_condition"] = {**data["flight_condition"], **plant["flight_condition"]}
    merged["model"] = model  # as written: hashes must not depend on the checkout's location
    return merged, []


def _set_dotted(raw: dict, dotted: str, value):
    table, _, key = dotted.rpartition(".")
    target = raw
    for part in table.split(".") if table else []:
        target = target.setdefault(part, {})
        if not isinstance(target, dict):  # reported as "TABLE: must be a table"
            return
    target[key] = value


def _dotted_problems(where, prefix, key) -> list[str]:
    """Problems of a dotted matrix key ``TABLE.KEY`` (``prefix`` names where it stands)."""
    table, _, leaf = key.partition(".")
    if table not in _TABLES or not leaf:
        return [f"{where}: {prefix}{key}: must name TABLE.KEY of plant, input, record, noise, "
                "identify, truth, turbulence or pilot"]
    if table == "noise" and leaf.startswith("input."):
        table, leaf = "noise.input", leaf.removeprefix("input.")
        if leaf not in SENSOR_PARAMS:
            return [unknown_key_message(where, f"{prefix}{table}", leaf, SENSOR_PARAMS)]
        return []
    # plant keys are the plant kind's, identify keys the method's: checked in every case
    if table not in ("plant", "identify") and leaf not in _SCHEMA[table]:
        return [unknown_key_message(where, f"{prefix}{table}", leaf, _SCHEMA[table])]
    return []


def _group_problems(where, key, values) -> list[str]:
    problems = []
    for i, group in enumerate(values):
        name = f"matrix.{key}[{i}]"
        if not isinstance(group.get("label"), str):
            problems.append(f"{where}: {name}.label: a group needs a label string")
        for dotted in group:
            if dotted != "label":
                problems += _dotted_problems(where, f"{name}.", dotted)
    return problems


def is_group(values) -> bool:
    """A matrix entry whose values are tables: each a bundle of dotted keys set together."""
    return isinstance(values, list) and bool(values) and all(isinstance(v, dict) for v in values)


def _matrix_problems(where, matrix) -> list[str]:
    problems = []
    for key, values in matrix.items():
        if is_group(values):
            if "." in key:
                problems.append(f"{where}: matrix.{key}: a group of tables is named by a plain "
                                "word (e.g. excitation), not TABLE.KEY")
            problems += _group_problems(where, key, values)
            continue
        if isinstance(values, list) and any(isinstance(v, dict) for v in values):
            problems.append(f"{where}: matrix.{key}: mixes tables and plain values; give all "
                            "values or make it a group of tables")
            continue
        problems += _dotted_problems(where, "matrix.", key)
        if not isinstance(values, list) or not values:
            problems.append(f"{where}: matrix.{key!r}: must be a non-empty list of values")
    return problems


def _input_end_s(inp: dict) -> float:
    """When the input of a resolved ``[input]`` table is over (0 for an input read from a file:
    its file is checked when it is read)."""
    return INPUT_KINDS[inp["kind"]].end_s(inp)


def _case_problems(where, case: Case, base_dir: Path) -> list[str]:
    problems = []
    rate, duration = case.record["rate_hz"], case.record["duration_s"]
    if duration * rate < MIN_SAMPLES:
        problems.append(f"{where}: record: {duration * rate:.0f} samples "
                        f"(duration_s * rate_hz); at least {MIN_SAMPLES} are needed")
    elif duration * rate > MAX_SAMPLES:
        problems.append(f"{where}: record: {duration * rate:.3g} samples "
                        f"(duration_s * rate_hz); at most {MAX_SAMPLES:.0e} are allowed")
    nyquist = math.pi * rate
    if case.input_end_s > duration:
        problems.append(f"{where}: input: the {case.input['kind']} input ends at "
                        f"{case.input_end_s:g} s, after record.duration_s = {duration:g}")
    spec = INPUT_KINDS[case.input["kind"]]
    top = case.input.get("freq_end_rad_s") if "freq_end_rad_s" in spec.params else None
    if top is not None and top >= nyquist:  # sampling theorem: the record cannot hold it
        problems.append(f"{where}: input.freq_end_rad_s: {top} rad/s must be below the Nyquist "
                        f"frequency {nyquist:.1f} rad/s of record.rate_hz = {rate}")
    if not problems:
        # the kind's own rules only once the record holds the input: a multisine numbers its
        # harmonics up to freq_end_rad_s over period_s (2e10 of them for a period of 1e10 s)
        problems += [f"{where}: input.{key}: {rule}"
                     for key, rule in spec.check(case.input, base_dir)]
    if not problems:
        problems += [f"{where}: input.{key}: {rule}"
                     for key, rule in spec.size_check(case.input, round(duration * rate))]
    hi = case.identify["band_rad_s"][1]
    if hi >= nyquist:
        problems.append(f"{where}: identify.band_rad_s: upper end {hi} rad/s must be below the "
                        f"Nyquist frequency {nyquist:.1f} rad/s of record.rate_hz = {rate}")
    problems += _form_problems(where, case)
    truth = case.truth
    if truth["criterion"] == "values":
        vals = truth.get("values")
        value_keys = _truth_value_keys(case)
        if not isinstance(vals, dict) or set(vals) != set(value_keys):
            problems.append(f"{where}: truth.values: must give exactly "
                            f"{', '.join(value_keys)} (the parameters of form "
                            f"{case.identify.get('form', 'q')!r})")
        elif not all(isinstance(v, _NUM) and not isinstance(v, bool) for v in vals.values()):
            problems.append(f"{where}: truth.values: every value must be a number")
    if truth.get("values") is not None and truth["criterion"] != "values":
        problems.append(f"{where}: truth.values: given, but truth.criterion is "
                        f"{truth['criterion']!r}; set criterion = \"values\" to use them")
    return problems


def _truth_value_keys(case: Case) -> tuple[str, ...]:
    """What ``[truth] values`` must give: the parameters of the case's form (bench.forms)."""
    from bench import forms

    name = case.identify.get("form", forms.DEFAULT_FORM)
    return forms.get(name if name in forms.FORMS else forms.DEFAULT_FORM).params


def _form_problems(where, case: Case) -> list[str]:
    """``[identify] form`` against the method's declared forms and ``[plant] outputs``."""
    from bench import forms

    form = case.identify.get("form", forms.DEFAULT_FORM)
    if form not in forms.FORMS:
        return []  # the choices rule has said so
    refusal = identifiers.form_refusal(case.identify["method"], form)
    if refusal:
        return [f"{where}: identify.form: {refusal}"]
    outputs = case.plant.get("outputs")
    problem = forms.form_problem(form, len(outputs) if isinstance(outputs, list) else 1)
    if problem:
        given = "plant.outputs" if outputs is not None else "the plant's one output"
        return [f"{where}: identify.form: {problem} ({given})"]
    return []


def _plant_problems(where, plant, base_dir) -> list[str]:
    from bench.plants import PLANT_KINDS, validate

    kind = plant.get("kind")
    if not isinstance(kind, str) or kind not in PLANT_KINDS:
        if not PLANT_KINDS:
            return [f"{where}: plant.kind: {PLANT_KINDS.none_registered()}"]
        # with neither kind nor model, a near miss of either is what the user meant to write
        misspelt = [unknown_key_message(where, "plant", k, ("kind", "model")) for k in plant
                    if kind is None and did_you_mean(k.strip().lower(), ("kind", "model"))]
        return misspelt + [f"{where}: plant.kind: must be one of {', '.join(PLANT_KINDS)}, "
                           f"got {kind!r}{did_you_mean(kind, PLANT_KINDS)}"]
    try:
        return validate(plant, where, base_dir)
    except PluginError as exc:
        return [f"{where}: plant.kind: {exc}"]


def _variant(raw, params) -> dict:
    """The scenario document with one case's matrix values set."""
    variant = copy.deepcopy(raw)
    for key, value in params.items():
        if isinstance(value, dict):  # a group: its label names the case, its keys set values
            for dotted, v in value.items():
                if dotted != "label":
                    _set_dotted(variant, dotted, v)
        else:
            _set_dotted(variant, key, value)
    return variant


def _build_case(where, base_dir, index, params, variant,
                ctx: _IdentifyContext) -> tuple[Case | None, list[str]]:
    problems = []
    for tname in ("input", "record", "noise", "identify", "truth", "turbulence"):
        table = variant.get(tname, {})
        if not isinstance(table, dict):
            problems.append(f"{where}: {tname}: must be a table")
        elif tname == "identify":
            problems += _identify_problems(where, table, ctx)
        elif tname == "noise":
            problems += _noise_problems(where, table)
        else:
            problems += _check_table(where, tname, table)
    if "pilot" in variant:
        problems += pilot_problems(variant["pilot"], where)
    truth_table = variant.get("truth")
    if isinstance(truth_table, dict) and "values" in truth_table and "criterion" not in truth_table:
        truth_table["criterion"] = "values"  # documented: "or explicit values: values = {...}"
    plant, plant_problems = _resolve_plant(where, base_dir, variant.get("plant", {}))
    problems += plant_problems
    if problems:
        return None, problems
    problems += _plant_problems(where, plant, base_dir)
    case = Case(index=index, params=params, plant=plant,
                identify=_identify_resolved(variant.get("identify", {}), ctx),
                noise=_noise_resolved(variant.get("noise", {})),
                pilot=dict(variant["pilot"]) if "pilot" in variant else None,
                **{t: _with_defaults(t, variant.get(t, {}))
                   for t in ("input", "record", "truth", "turbulence")})
    problems += _case_problems(where, case, base_dir)
    problems += _pilot_case_problems(where, case)
    problems += _gust_path_problems(where, case)
    return case, problems


def _gust_path_problems(where, case: Case) -> list[str]:
    """A turbulent case on a plant whose table declares no gust path (module docstring)."""
    from bench import plants

    kind = case.plant.get("kind")
    if case.calm or not isinstance(kind, str):
        return []
    try:
        gust_keys = plants.kind(kind).gust_keys
    except (KeyError, PluginError):  # an unknown or broken kind: _plant_problems said so
        return []
    if not gust_keys or any(k in case.plant for k in gust_keys):
        return []
    return [f"{where}: turbulence.severity: {case.turbulence['severity']!r} needs a plant with a "
            f"gust path, and this {kind} plant has none (give plant."
            f"{' / plant.'.join(gust_keys)}, or severity \"none\")"]


def _noise_problems(where, table) -> list[str]:
    """Every problem of ``[noise]`` and ``[noise.input]`` (module docstring), one line each."""
    problems = sensor_problems(table, where, "noise", ignore=_NOISE_OWN)
    problems += check_table(where, "noise", {k: table[k] for k in ("input_level",) if k in table},
                            {"input_level": _SCHEMA["noise"]["input_level"]})
    sensors = {"noise": table}
    if "input" in table:
        problems += sensor_problems(table["input"], where, "noise.input")
        if isinstance(table["input"], dict):
            sensors["noise.input"] = table["input"]
        if "input_level" in table:
            problems.append(f"{where}: noise.input_level: give the stick's noise either as "
                            "noise.input_level or in [noise.input], not both")
    for name, sensor in sensors.items():
        if sensor.get("kind", "white") == "white" and "correlation_s" in sensor:
            problems.append(f"{where}: {name}.correlation_s: only for kind = \"gauss-markov\" "
                            "(white noise has no correlation time)")
    return problems


def _noise_resolved(table) -> dict:
    """``noise.level`` and ``noise.input_level`` always (interface v1), the other sensor keys
    and ``[noise.input]`` only where they differ from their defaults; a ``[noise.input]`` of a
    level alone is v1's ``input_level``. Equal sensors resolve equal (digests)."""
    # level and input_level as written, as interface v1 resolved them (the digest hashes them)
    out = {"level": table.get("level", SENSOR_PARAMS["level"].default),
           "input_level": table.get("input_level", 0.0),
           **_non_default({k: v for k, v in table.items() if k not in ("level", *_NOISE_OWN)})}
    stick = _non_default(table.get("input", {}))
    if set(stick) == {"level"}:
        out["input_level"] = stick["level"]
    elif stick:
        out["input"] = stick
    return out


def _non_default(sensor: dict) -> dict:
    """The keys of a sensor table not at their declared defaults, coerced."""
    values = {k: SENSOR_PARAMS[k].coerce(v) for k, v in sensor.items()}
    return {k: v for k, v in values.items() if v != SENSOR_PARAMS[k].default}


# the pitch-rate outputs a stepped pilot's crossover gain may be resolved on (bench.pilot)
_JSBSIM_PITCH_RATES = ("velocities/q-rad_sec", "velocities/q-aero-rad_sec")


def _pilot_case_problems(where, case: Case) -> list[str]:
    """A pilot on a plant it cannot fly. tf plants (output pitch rate) are closed exactly
    (``bench.pilot.closed_loop``); JSBSim and Co-Simulation FMU plants step the pilot in their
    own loop (``bench.pilot.flown_by``), perceiving the attitude, with the crossover gain
    resolved on their pitch-rate output: one output, a pitch rate."""
    kind = case.plant.get("kind")
    if case.pilot is None or kind == "tf":
        return []
    if kind not in STEPPED_KINDS:
        return [f"{where}: pilot.kind: a pilot in the loop needs a plant whose simulation can "
                f"fly it (tf, {', '.join(STEPPED_KINDS)}); this plant is {kind!r}"]
    outputs = case.plant.get("outputs")
    if outputs is not None and len(outputs) > 1:
        return [f"{where}: plant.outputs: a pilot in the loop flies a plant of one output "
                f"(its pitch rate), got {len(outputs)}"]
    if kind == "jsbsim":
        prop = case.plant.get("output_property", "velocities/q-rad_sec")
        if prop not in _JSBSIM_PITCH_RATES:
            return [f"{where}: plant.output_property: a pilot in the loop needs the pitch rate "
                    f"({' or '.join(_JSBSIM_PITCH_RATES)}), got {prop!r}"]
    if kind == "fmu" and case.plant.get("fmi_type", "CoSimulation") != "CoSimulation":
        return [f"{where}: plant.fmi_type: a pilot in the loop is stepped by the bench, which "
                f"needs \"CoSimulation\", got {case.plant.get('fmi_type')!r}"]
    return []


def _digest(cases) -> str:
    """Hash of what the cases mean. [identify] enters as interface v1 resolved it, so studies
    and baselines stay comparable as methods declare settings: the v1 keys always (end_terms
    was in every case, whatever the method), any other setting only where it is not at its
    declared default."""
    docs = []
    for case in cases:
        params = identifiers.info(case.identify["method"]).params
        ident = {k: v for k, v in case.identify.items()
                 if k in _V1_IDENTIFY or k not in params
                 or _canonical(v) != _canonical(params[k].default)}
        ident.setdefault("end_terms", Settings.end_terms)
        if ident.get(REFERENCE_PARAM.name) == REFERENCE_PARAM.default:
            del ident[REFERENCE_PARAM.name]
        fields = {f.name: getattr(case, f.name) for f in dataclasses.fields(case)
                  if (f.name != "turbulence" or not case.calm)  # "none" is no table
                  and (f.name != "pilot" or case.pilot is not None)}
        docs.append({**fields, "plant": case.shaping_plant, "identify": ident})
    return hashlib.sha256(json.dumps(docs, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _canonical(value) -> str:
    return json.dumps(value, sort_keys=True, default=str)


def _integer_problems(where, node, name="") -> list[str]:
    """Integers outside the 64-bit range of TOML v1.0.0 ("Integer"), which Python's reader lets
    through: no number of the bench is that large, and converting them to float overflows."""
    if isinstance(node, dict):
        return [p for k, v in node.items()
                for p in _integer_problems(where, v, f"{name}.{k}" if name else k)]
    if isinstance(node, list):
        return [p for i, v in enumerate(node) for p in _integer_problems(where, v, f"{name}[{i}]")]
    if isinstance(node, int) and not -(2**63) <= node < 2**63:
        return [f"{where}: {name}: integer out of TOML's 64-bit range"]
    return []


def _error(problems: list[str]) -> ScenarioError:
    """The error of ``problems``: one line each (line breaks inside one escaped), each once."""
    return ScenarioError("\n".join(dict.fromkeys(p.translate(_LINE_BREAKS) for p in problems)))


def loads(text: str, path: Path | str = "<string>") -> Scenario:
    """Validate scenario ``text`` (as read from ``path``, which anchors relative paths)."""
    path = Path(path)
    where = str(path)
    try:
        raw = tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer of more than 4300 digits
        raise ScenarioError(f"{where}: not valid TOML ({exc})") from None
    integer_problems = _integer_problems(where, raw)
    problems = integer_problems + _check_table(where, "", raw)
    if isinstance(raw.get("name"), str) and not _NAME_RULE.fullmatch(raw["name"]):
        problems.append(f"{where}: name: letters, digits, '_', '.' and '-' only, starting with a "
                        f"letter or digit (it names the default output folder), got "
                        f"{raw['name']!r}")
    if raw.get("schema_version", SCHEMA_VERSION) != SCHEMA_VERSION and "schema_version" in raw:
        problems.append(f"{where}: schema_version: this bench reads version {SCHEMA_VERSION}, "
                        f"got {raw['schema_version']!r}")
    matrix = raw.get("matrix", {}) if isinstance(raw.get("matrix", {}), dict) else {}
    matrix_problems = _matrix_problems(where, matrix)
    problems += matrix_problems
    report = raw.get("report", {})
    if isinstance(report, dict):
        problems += _check_table(where, "report", report)
    verdict, verdict_problems = _verdict_table(where, path.parent, raw.get("verdict", {}))
    problems += verdict_problems
    if (matrix_problems or integer_problems
            or not all(isinstance(raw.get(t), dict) for t in ("plant", "input"))):
        raise _error(problems)
    keys = list(matrix)
    combos = list(itertools.product(*(matrix[k] for k in keys))) if keys else [()]
    cases, base_dir = [], path.parent.resolve()
    in_cases: dict[str, list[str]] = {}
    chosen_all = [dict(zip(keys, combo, strict=True)) for combo in combos]
    variants = [_variant(raw, chosen) for chosen in chosen_all]
    ctx = _IdentifyContext.of(dict.fromkeys(
        m for m in (_method_of(v.get("identify", {})) for v in variants)
        if isinstance(m, str) and m in identifiers.REGISTRY))
    for index, (chosen, variant) in enumerate(zip(chosen_all, variants, strict=True)):
        case, case_problems = _build_case(where, base_dir, index, chosen, variant, ctx)
        params = {k: (v["label"] if isinstance(v, dict) else v) for k, v in chosen.items()}
        if case is not None:
            case = dataclasses.replace(case, params=params)
            cases.append(case)
        label = ", ".join(f"{k}={v!r}" for k, v in params.items())
        for p in case_problems:
            in_cases.setdefault(p, []).append(label)
    for p, labels in in_cases.items():
        if len(combos) == 1 or len(labels) == len(combos):
            problems.append(p)  # the same in every case: say it once
        elif len(labels) == 1:
            problems.append(f"{p} [in case {labels[0]}]")
        else:
            problems.append(f"{p} [in {len(labels)} cases, e.g. {labels[0]}]")
    if problems:
        raise _error(problems)
    digest = _digest(cases)
    return Scenario(name=raw["name"], path=path, seed=raw.get("seed", 0),
                    seeds=raw.get("seeds", 100), description=raw.get("description", ""),
                    matrix=matrix, report=_with_defaults("report", report),
                    cases=tuple(cases), digest=digest, raw=raw, verdict=verdict,
                    base_dir=base_dir)


def _verdict_table(where, base_dir: Path, table) -> tuple[dict, list[str]]:
    """``[verdict]``: its keys, and the boundaries file read and validated (one problem a line).

    The file's rules are the criterion's own (:mod:`bench.score.user_boundaries`), as the
    ``[identify]`` keys are the identifier's."""
    if not isinstance(table, dict):
        return {}, []
    problems = _check_table(where, "verdict", table)
    name = table.get("boundaries")
    if problems or not name:
        return {}, problems
    from bench.score import user_boundaries

    file = (base_dir / name).resolve()
    try:
        user_boundaries.load(file)
    except user_boundaries.BoundariesError as exc:
        return {}, [f"{where}: verdict.boundaries: {line}" for line in exc.problems]
    with open(file, "rb") as fh:
        content = tomllib.load(fh)
    return {"boundaries": {"path": str(file), "content": content}}, []


def load(path) -> Scenario:
    """Read and validate the scenario file at ``path``."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such scenario file") from None
    except (IsADirectoryError, UnicodeDecodeError):
        raise ScenarioError(f"{path}: not a readable TOML text file") from None
    return loads(text, path)
