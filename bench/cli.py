"""The ``loes-bench`` command line (the README's command reference). Exit codes: 0 success,
1 a check failed, 2 bad usage or bad input (one line per problem on stderr, no traceback)."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import time
from pathlib import Path

from bench.errors import BenchError

__all__ = ["main"]


class _UsageError(BenchError):
    pass


def _emit_json(doc, target):
    """Write one JSON document to ``target`` ('-' for stdout); atomically for a file."""
    from bench.jsonio import dumps

    text = dumps(doc)
    if target == "-":
        sys.stdout.write(text)
        return
    _write_text(target, text)


def _write_text(target, text):
    """Write ``text`` to the file ``target`` atomically (a ``.part`` file, then renamed)."""
    from bench.jsonio import write_text_atomic

    try:
        write_text_atomic(target, text)
    except OSError as exc:
        raise _UsageError(f"{target}: cannot write the file ({exc.strerror or exc})") from None


def _check_output(target, option, folder=False):
    """Before any work: an output path (a file, or a ``folder``) that cannot be written is a
    usage error."""
    if not target or target == "-":
        return
    path = Path(target)
    if folder and path.exists() and not path.is_dir():
        raise _UsageError(f"{option} {target}: exists and is not a folder")
    if not folder and path.is_dir():
        raise _UsageError(f"{option} {target}: is a folder; give a file path")
    parent = path if folder else path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise _UsageError(f"{option} {target}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise _UsageError(f"{option} {target}: {parent} is not writable")


def _progress(total):
    from tqdm import tqdm

    return tqdm(total=total, file=sys.stderr, unit="run", disable=None, mininterval=1.0)


def _log(msg):
    print(msg, file=sys.stderr)


# --- commands --------------------------------------------------------------------------------

RESULTS_DIR = Path("results")  # git-ignored; only an explicit --out writes into reports/


def _default_out(name: str, kind: str | None = None) -> Path:
    """The one folder rule: ``results/NAME`` (``results/KIND/NAME``), NAME the scenario's."""
    return RESULTS_DIR / kind / name if kind else RESULTS_DIR / name


def cmd_run(args) -> int:
    from bench.study.progress import PhaseClock, split_runs

    clock = PhaseClock(started=getattr(args, "started_s", None))  # "done in": the command's
    from bench import scenario
    from bench.report import tables as report
    from bench.report.plotting import DEFAULT_FORMATS, FORMATS, figure_formats
    from bench.study import harness
    from bench.study.prepare import prepare_all
    from bench.study.results import result_document

    sc = scenario.load(args.scenario)
    seeds = args.seeds if args.seeds is not None else sc.seeds
    if seeds < 1:
        raise _UsageError(f"--seeds: must be at least 1, got {seeds}")
    out = Path(args.out) if args.out else _default_out(sc.name)
    if out.exists() and not out.is_dir():
        raise _UsageError(f"--out {out}: exists and is not a folder")
    workers = args.workers if args.workers is not None else harness.default_workers()
    if workers < 1:
        raise _UsageError(f"--workers: must be at least 1, got {workers}")
    if args.dask:
        harness.check_scheduler(args.dask)
    clock.add("setup", clock.wall())  # loading the bench and the scenario
    with clock.phase("truth", total=len(sc.cases), unit="case") as step:
        preps = prepare_all(sc, progress=step)  # every plant and truth before anything is written
    store = harness.open_store(sc, out, resume=args.resume, fresh=args.fresh)
    with store:
        _log(f"{sc.name}: {len(sc.cases)} cases x {seeds} seeds -> {out}")
        wall = harness.run_study(sc, seeds, store, workers=workers, progress=_progress,
                                 dask_address=args.dask, preps=preps)
        for phase, seconds in split_runs(store.runs(), wall).items():
            clock.add(phase, seconds)
        with clock.phase("report", total=report.REPORT_STEPS) as step, \
                figure_formats(FORMATS if args.svg else DEFAULT_FORMATS):
            doc = result_document(store)
            doc["wall_seconds"] = wall
            _emit_json(doc, out / "results.json")
            written = report.write_report(store, out, doc, progress=step)
    _log(f"{sc.name}: {clock.done_line()}; report: {', '.join(str(p) for p in written)}")
    if args.json:
        _emit_json(doc, args.json)
    return _run_failures(doc, args.allow_failures)


def _run_failures(doc, allowed) -> int:
    """Per case, failed runs and refused estimates on stderr; 1 when a run failed in the plant
    or by a bug (``bench.study.results.LOUD_FAILURES``) unless ``allowed``."""
    from bench.study.results import LOUD_FAILURES, failure_lines

    for line in failure_lines(doc):
        _log(line)
    loud = {k for c in doc["cases"] for k in c["failed_runs"]["kinds"] if k in LOUD_FAILURES}
    if loud and not allowed:
        _log(f"{doc['scenario']}: runs failed ({', '.join(sorted(loud))}): exit 1 "
             "(--allow-failures keeps exit 0)")
        return 1
    return 0


def cmd_identify(args) -> int:
    settings = _identify_settings(args)  # option errors before the file is read
    records, channels = _identify_records(args)
    docs = [_identify_one(args, settings, record, channels,
                          args.report and (Path(args.report) / f"window-{k}" if len(records) > 1
                                           else args.report))
            for k, record in enumerate(records, start=1)]
    doc = docs[0] if len(docs) == 1 else {**docs[0], "windows": docs}
    if args.json:
        _emit_json(doc, args.json)
    if args.json != "-":
        for k, one in enumerate(docs, start=1):
            if len(docs) > 1:
                w = one["data"]["source"]["window"]
                print(f"window {k} of {len(docs)}: {w['t0_s']:.6g} to {w['t1_s']:.6g} s")
            _print_estimate(one)
    failed = [one["failed"] for one in docs if one.get("failed")]
    for why in failed:
        _log(f"identify: the fit failed: {why}"
             + ("" if args.allow_failed else " (exit 1; --allow-failed keeps exit 0)"))
    return 1 if failed and not args.allow_failed else 0


def cmd_watch(args) -> int:
    from bench.stream import command

    command.check_options(args)
    settings = _identify_settings(args)
    return command.run(args, settings, None if args.data == "-" else _identify_records(args)[0])


def _identify_records(args):
    """The data-reading part of ``identify``: one record per window, offsets removed."""
    from bench.record import remove_offsets
    from bench.records import read_record

    if (args.nz is None) != (args.alpha is None):
        raise _UsageError("--nz and --alpha: give both columns (n/alpha is the slope of one on "
                          "the other) or neither")
    channels = {"nz": args.nz, "alpha": args.alpha} if args.nz is not None else None
    window = args.window
    if window is not None and window != ["auto"]:
        try:
            t0, t1 = (float(v) for v in window)
        except ValueError:
            raise _UsageError(f"--window: give T0 T1 (seconds) or auto, got "
                              f"{' '.join(window)}") from None
        window = (t0, t1)
    elif window == ["auto"]:
        window = "auto"
    output = args.output[0] if len(args.output) == 1 else args.output
    extra = dict(channels or {})
    if args.airspeed_column is not None:
        extra["airspeed"] = args.airspeed_column
    records = read_record(args.data, args.time, args.input, output, rate_hz=args.rate,
                          window=window, input_scale=args.input_scale,
                          output_unit=args.output_unit, hold=args.hold, channels=extra or None,
                          accel_axis=args.accel_axis, accel_station_m=args.accel_station)
    return [remove_offsets(r, args.remove_offset) for r in records], channels


def _identify_one(args, settings, record, channels, report) -> dict:
    """Identify one record (the ``identify`` options ``args``); the report into ``report``."""

    from bench import forms, identify
    from bench.errors import DataError, IdentificationError
    from bench.score.stats import STAT_KEYS

    band = settings.band_rad_s
    nyquist = math.pi / record.dt
    if band[1] >= nyquist:
        raise _UsageError(f"--band: upper end {band[1]} rad/s must be below the Nyquist "
                          f"frequency {nyquist:.2f} rad/s of {args.data}"
                          + _milliseconds_hint(record.dt, args.time))
    form = settings.form
    refusal = identify.form_refusal(args.method, form)
    if refusal:
        raise _UsageError(f"--form {form}: {refusal}")
    problem = forms.form_problem(form, record.n_outputs)
    if problem:
        raise _UsageError(f"{args.data}: --form {form}: {problem} (--output given "
                          f"{record.n_outputs} time(s))")
    if form != forms.DEFAULT_FORM and (args.category is not None or report):
        raise _UsageError(f"--form {form}: --category and --report judge and plot the form "
                          "'q' only")
    from bench.records import conventions

    units = conventions.form_units(record.provenance, forms.get(form).outputs, args.output,
                                   args.data)
    est, decision = _identified(args, settings, record)
    doc = {**est.to_dict(), **_decision_doc(est, decision)}
    doc["data"] = {"file": str(args.data), "samples": len(record.time_s),
                   "rate_hz": 1.0 / record.dt, "duration_s": record.duration_s,
                   "hold": record.hold, "points": settings.points,
                   "remove_offset": args.remove_offset,
                   "columns": {"time": args.time, "input": args.input,
                               "output": args.output[0] if len(args.output) == 1
                               else args.output},
                   "source": record.provenance}
    est_values = doc["estimate"]
    conventions_doc, airspeed_column = conventions.describe(
        record, args.input_scale, args.accel_axis, args.accel_station, args.airspeed_column,
        units, band)
    doc["conventions"] = conventions_doc
    # the verdict's V: --airspeed, else the record's own column (this window's mean)
    airspeed = args.airspeed if args.airspeed is not None else airspeed_column
    if args.category is None and (args.n_alpha is not None or args.airspeed is not None
                                  or args.aircraft_class is not None or args.boundaries):
        raise _UsageError("--n-alpha, --airspeed, --class and --boundaries are for the "
                          "verdict: give --category too")
    if args.category is not None:
        if None in (est_values.get(k) for k in STAT_KEYS):
            raise IdentificationError(f"{args.data}: no finite estimate to judge "
                                      f"({doc['reason']})")
        n_alpha, source = args.n_alpha, "--n-alpha"
        if n_alpha is None and channels:
            from bench.score.n_alpha import record_n_alpha

            measured = record_n_alpha(record.channels["nz"], record.channels["alpha"],
                                      args.alpha_unit, args.nz, args.alpha)
            if measured is None:
                raise DataError(f"{args.data}: columns {args.nz!r} on {args.alpha!r}: no "
                                "positive slope, so no n/alpha from the record")
            n_alpha, source = measured.value, measured.detail
        elif n_alpha is None and airspeed is not None:
            from bench.score.n_alpha import AIRSPEED_CAVEAT

            source = (f"airspeed: {AIRSPEED_CAVEAT}, V from "
                      + ("--airspeed" if args.airspeed is not None
                         else f"the mean of --airspeed-column {args.airspeed_column!r}"))
        from bench.score import compose

        pitch = compose.loes_pitch_criteria(est_values["zeta"], est_values["omega_rad_s"],
                                            est_values["tau_s"],
                                            est_values["inv_t_theta2_rad_s"], args.category)
        v = _level_verdict(est_values["zeta"], est_values["omega_rad_s"], est_values["tau_s"],
                           est_values["inv_t_theta2_rad_s"], n_alpha, airspeed,
                           args.category, f"{args.data}: the identified LOES's",
                           aircraft_class=args.aircraft_class, extra_criteria=_boundaries(args),
                           extra_inputs=compose.bandwidth_inputs(pitch))
        doc["verdict"] = v.to_dict()
        doc["n_alpha_source"] = source
        _add_level_uncertainty(doc, est.theta, est.cov, v, airspeed)
    from bench.report.flight import assess, usable

    refused = None if decision.accepted else str(decision)
    if form == forms.DEFAULT_FORM:
        doc["failed"] = refused or usable(doc)
        doc, _ = assess(record, doc)
    else:  # the flight report's fit and plots are the q form's
        doc["failed"] = refused
    doc["warnings"] = _identify_warnings(doc, settings)
    from bench.rest import end_of_record, rest_warning  # issue 23: leakage of a record not at rest

    doc["rest_at_end"] = end_of_record(record.time_s, record.outputs, band[0], args.output)
    if rest_warning(doc["rest_at_end"], band[0]):
        doc["warnings"].append(rest_warning(doc["rest_at_end"], band[0]))
    doc["warnings"] += conventions.warnings(conventions_doc)
    from bench.score.record_ties import n_alpha_ties

    alpha = (None if "alpha" not in record.channels else record.channels["alpha"]
             * (math.pi / 180 if args.alpha_unit == "deg" else 1.0))
    doc["n_alpha_ties"] = n_alpha_ties(doc, units[:2] == ["rad/s", "g"], airspeed_column,
                                       args.airspeed_column, record.channels.get("nz"), alpha)
    if report:
        from bench.report.flight import write_identify_report

        try:
            doc, paths = write_identify_report(record, doc, report)
        except OSError as exc:
            raise _UsageError(f"--report {report}: cannot write the report "
                              f"({exc.strerror or exc})") from None
        _log(f"identify: report {', '.join(str(p) for p in paths)}")
        if doc["fit"].get("skipped"):
            _log(f"identify: no fit in the report: {doc['fit']['skipped']}")
    return doc


def _identified(args, settings, record):
    """``(estimate, decision)``: the identifier on the record and the bench's acceptance rule
    on its estimate (``bench.score.acceptance``). A documented failure (``BenchError``) is the
    user's one line; any other exception inside the identifier is a bug: its traceback on
    stderr, then exit 1 (:class:`_IdentifierBug`)."""
    from bench import identify
    from bench.score import acceptance

    try:
        est = identify.get(args.method)(record, settings)
        return est, acceptance.judge(est, tau_max_s=settings.tau_max_s,
                                     record_s=record.duration_s,
                                     band_rad_s=settings.band_rad_s)
    except BenchError:
        raise
    except Exception as exc:
        raise _IdentifierBug(f"{args.data}: refused: {acceptance.BUG}: identifier "
                             f"{args.method!r} raised {type(exc).__name__}: {exc}") from exc


def _decision_doc(est, decision) -> dict:
    """The acceptance keys of ``identify --json``: ``converged`` is the bench's decision (the
    runs whose estimates count, as in ``run --json``), the identifier's own flag beside it."""
    return {"converged": decision.accepted, "accepted": decision.accepted,
            "refusal": decision.refusal, "refusal_detail": decision.detail,
            "identifier_converged": bool(est.converged)}


class _IdentifierBug(Exception):
    """An undocumented exception inside an identifier during ``identify``."""


def _milliseconds_hint(dt, time_name) -> str:
    """A time step of 1 to 1000 "seconds" is the step of a time in milliseconds, said so."""
    if not 1.0 <= dt <= 1000.0:
        return ""
    return (f"; the time {time_name!r} steps by {dt:.6g} per sample, which looks like "
            f"milliseconds ({1000.0 / dt:.6g} samples/s): give the time in seconds")


def _identify_settings(args):
    """The chosen method's settings from the options (its declarations, ``bench.identify``);
    an option of another method is a usage error."""
    from bench import identify
    from bench.checks import BAND

    if args.method not in identify.REGISTRY:  # only when none is registered (else argparse)
        raise _UsageError(f"--method {args.method}: {identify.REGISTRY.none_registered()}")
    ident = identify.info(args.method)
    values = {}
    for p in ident.params.values():
        given = getattr(args, _setting_dest(p.name), None)
        value = p.command_default if given is None else given
        rule = p.problem(list(value) if p.type is BAND else value)
        if rule:
            raise _UsageError(f"{p.flag}: {rule}")
        values[p.name] = value
    for name, p in _SETTING_OPTIONS.items():
        if name not in ident.params and getattr(args, _setting_dest(name), None) is not None:
            owners = [m for m, params in _SETTING_OWNERS.items() if name in params]
            raise _UsageError(f"{p.flag}: a setting of {', '.join(owners)}, not of "
                              f"--method {args.method}")
    return identify.settings_for(args.method, values)


def _identify_warnings(doc, settings) -> list[str]:
    """What a reader of the estimate must know: a failed or unstable fit, a delay on its bound,
    a 95 % interval that spans a MIL-STD-1797A level boundary."""
    from bench import loes

    out = []
    if not doc.get("identifier_converged", doc["converged"]):
        out.append(f"not converged: {doc['reason']}")
    if doc.get("refusal") is not None:
        out.append(f"refused by the bench: {doc['refusal']}: {doc['refusal_detail']}")
    if doc.get("form", "q") != "q":
        return out + _form_delay_warnings(doc, settings)
    theta = [doc["estimate"].get(k) for k in loes.PARAMS]
    if None not in theta and not loes.is_stable(theta):
        out.append(f"unstable LOES: {loes.UNSTABLE_REASON}")
    tau = doc["estimate"].get("tau_s")
    # time-oe's trust region stays a rounding inside its bounds: within 1 ns is on the bound
    if tau is not None and doc["method"] in ("czt-eem-oem", "time-oe") and min(
            abs(tau), abs(tau - settings.tau_max_s)) <= 1e-9:
        out.append(f"tau_s {tau:g} s is on its bound [0, {settings.tau_max_s:g}] (--tau-max): "
                   "the data may want a delay outside it; its standard error means little")
    v = doc.get("verdict")
    if v:
        out += _interval_warnings(doc, v)
    return out


def _form_delay_warnings(doc, settings) -> list[str]:
    """A form's delay on its bound [0, tau_max] (the q form's: :func:`_identify_warnings`)."""
    from bench import forms

    out = []
    for name in forms.get(doc["form"]).delays:
        tau = doc["estimate"].get(name)
        if tau is not None and min(abs(tau), abs(tau - settings.tau_max_s)) <= 1e-9:
            out.append(f"{name} {tau:g} s is on its bound [0, {settings.tau_max_s:g}] "
                       "(--tau-max): the data may want a delay outside it; its standard error "
                       "means little")
    return out


def _interval_warnings(doc, v) -> list[str]:
    from bench.score.compose import interval_warnings

    return interval_warnings(doc["estimate"], doc["std_error"], v)


def _print_estimate(doc):
    from bench.report.flight import (
        level_lines,
        objective_text,
        other_std_error,
        provenance_lines,
        std_error_text,
    )

    est, se = doc["estimate"], doc["std_error"]
    other = other_std_error(doc)
    state = ("converged" if doc["identifier_converged"] else "NOT converged") + (
        "" if doc["accepted"] else f", refused: {doc['refusal']}")
    print("record:")
    for line in provenance_lines(doc):
        print(f"  {line.replace('`', '')}")
    print(f"method {doc['method']}, band {doc['band_rad_s'][0]:g}-{doc['band_rad_s'][1]:g} "
          f"rad/s: {state} ({doc['reason']}), {doc['iterations']} iterations")
    print(f"  {std_error_text(doc).replace('`', '')}")
    for key in est:
        v, e, o = est[key], se.get(key), other.get(key)
        print(f"  {key:20s} {v if v is None else f'{v:12.6g}'}  +- "
              f"{e if e is None else f'{e:.3g}'}"
              + (f"  ({'white' if doc['covariance'].startswith('coloured') else 'coloured'} "
                 f"{o if o is None else f'{o:.3g}'})" if other else ""))
    fit = doc.get("fit", {})
    if fit.get("mil_std_J_measured") is not None:
        time_fit = fit.get("time_fit_percent")
        print(f"fit quality: MIL-STD-1797A J = {fit['mil_std_J_measured']:.3g} against the "
              f"record's Y/U at {fit['j_points']} well-excited points (the J of --report)"
              + (f"; time-domain fit {time_fit:.1f} %" if time_fit is not None else ""))
    elif fit.get("skipped"):
        print(f"fit quality: none ({fit['skipped']})")
    elif doc.get("form", "q") != "q":
        print(f"fit quality: none for the form {doc['form']} (the time-domain fit, the J "
              "against the record's response and --report are the q form's)")
    if doc.get("form", "q") == "q":
        print(f"  {objective_text(doc).replace('`', '')}")
    else:
        print(f"  objective ({doc.get('cost_definition', 'its own definition')}) "
              f"{doc['cost']:.6g}; form {doc['form']}, outputs {', '.join(doc['outputs'])}")
    v = doc.get("verdict")
    if v:
        from bench.score.compose import verdict_lines

        print(f"MIL-STD-1797A 4.2.1.2 (MIL-F-8785C numbers) category {v['category']}: Level "
              f"{v['level']} overall ("
              + ", ".join(f"{k} Level {lv}" for k, lv in v["criteria"].items()) + ")")
        for line in verdict_lines(v):
            print(line)
        if v.get("cap") is not None:
            print(f"  CAP {v['cap']:.4g} 1/(g s^2) with n/alpha "
                  f"{v['inputs']['n_alpha_g_per_rad']:.4g} g/rad ({doc.get('n_alpha_source')}); "
                  f"{_cap_limits_text(v['category'], v.get('class'))}")
        for line in level_lines(v):
            print(f"  {line}")
    _print_pitch_criteria(doc.get("pitch_criteria"), record=True)
    for w in doc.get("warnings", []):
        print(f"warning: {w}")


def _print_pitch_criteria(criteria, record=False) -> None:
    """The LOES-free cross-checks beside the verdict (bench.score.bandwidth), in words."""
    from bench.report.labels import bandwidth_text, dropback_text

    if not criteria:
        return
    print("beside the LOES verdict (bench/score/bandwidth.py):")
    if record:
        print("  pitch-attitude bandwidth (MIL-STD-1797A 4.2.1.2, no Level), record's Y/U: "
              f"{bandwidth_text(criteria.get('record_bandwidth'))}")
    print(f"  pitch-attitude bandwidth (MIL-STD-1797A 4.2.1.2, no Level), LOES: "
          f"{bandwidth_text(criteria.get('loes_bandwidth'))}")
    print(f"  Gibson dropback, LOES: {dropback_text(criteria.get('loes_dropback'))}")


def _cap_limits_text(category, aircraft_class=None) -> str:
    from bench.score.compose import cap_limits_text

    return cap_limits_text(category, aircraft_class)


def cmd_truth(args) -> int:
    from bench import scenario
    from bench.study.prepare import prepare_all

    sc = scenario.load(args.scenario)
    preps = prepare_all(sc)  # a plant that cannot be built names the scenario file
    seen, truths = set(), []
    for case in sc.cases:
        prep = preps[case.index]
        key = (case.truth_key, case.record_key, case.identify["band_rad_s"].__repr__(),
               case.identify["points"])
        if key in seen:
            continue
        seen.add(key)
        truths.append({"params": case.params, "truth": prep.truth.to_dict(),
                       "truth_complex_ls": prep.truth_cls.to_dict()})
    doc = {"schema_version": 1, "scenario": sc.name, "truths": truths}
    if args.json:
        _emit_json(doc, args.json)
    if args.json != "-":
        for t in truths:
            tr, cl = t["truth"], t["truth_complex_ls"]
            print(f"[{', '.join(f'{k}={v}' for k, v in t['params'].items()) or 'base'}]")
            for name, d in (("MIL-STD-1797A", tr), ("complex LS", cl)):
                print(f"  {name:14s} zeta {d['zeta']:.4f}  omega {d['omega_rad_s']:.4f} rad/s  "
                      f"tau {1e3 * d['tau_s']:.1f} ms  1/T_theta2 {d['inv_t_theta2_rad_s']:.4f}"
                      f"  J {d['cost']:.3f}")
    return 0


def cmd_validate(args) -> int:
    from bench import scenario
    from bench.study.prepare import check_plants

    bad = 0
    for path in args.scenarios:
        try:
            sc = scenario.load(path)
        except BenchError as exc:
            bad += 1
            for line in str(exc).splitlines():
                print(line, file=sys.stderr)
            continue
        try:  # build every plant too: names checked against the model, trim, FMU variables
            check_plants(sc)
        except BenchError as exc:
            bad += 1
            for line in str(exc).splitlines():
                print(line, file=sys.stderr)
            continue
        print(f"{path}: ok ({len(sc.cases)} cases x {sc.seeds} seeds)")
    return 2 if bad else 0


def cmd_list(args) -> int:
    from bench import identify, plants
    from bench.errors import PluginError
    from bench.identify.base import COMMON_SETTINGS
    from bench.inputs import INPUT_KINDS, PARAMS

    broken = []

    def entry(name, load):
        try:
            return load(name)
        except PluginError as exc:
            broken.append(str(exc))
            print(f"  {name:14s} (cannot be loaded; see the error below)")
            return None

    print(f"identifiers (entry points of {identify.REGISTRY.group}):")
    for name in identify.REGISTRY:
        ident = entry(name, identify.info)
        if ident is not None:
            print(f"  {name:14s} {ident.description or '(no description)'}")
            for p in ident.settings:
                print(f"      {p.describe()}")
    print("  settings of every identifier:")
    for p in COMMON_SETTINGS:
        print(f"      {p.describe()}")
    print(f"plant kinds (entry points of {plants.PLANT_KINDS.group}):")
    for name in plants.PLANT_KINDS:
        kind = entry(name, plants.kind)
        if kind is not None:
            print(f"  {name:14s} {kind.description or '(no description)'}")
            details = [f"keys: {', '.join(kind.keys)}"] if kind.keys else []
            if kind.path_keys:
                details.append(f"files: {', '.join(kind.path_keys)}")
            if kind.channels:
                details.append("channels: " + ", ".join(f"{role} = {channel}" for role, channel
                                                        in kind.channels.items()))
            for line in details:
                print(f"      {line}")
    print("inputs:      " + ", ".join(INPUT_KINDS))
    for name, spec in INPUT_KINDS.items():
        print(f"  {name:14s} {spec.description} ({', '.join(spec.params)})")
    print("  input parameters:")
    for p in PARAMS.values():
        print(f"      {p.describe()}")
    here = Path("scenarios")
    if here.is_dir():
        print("scenarios:")
        for p in sorted(here.rglob("*.toml")):
            print(f"  {p}")
    for registry in (identify.REGISTRY, plants.PLANT_KINDS):
        if not registry:
            broken.append(registry.none_registered())
    for line in broken:
        print(f"loes-bench list: {line}", file=sys.stderr)
    return 2 if broken else 0


def _estimate_values(path) -> dict:
    """zeta, omega, tau and 1/T_theta2 from an ``identify --json`` document."""
    from bench.score.stats import STAT_KEYS

    try:
        doc = json.loads(Path(path).read_text())
        est = doc["estimate"]
        return {k: float(est[k]) for k in STAT_KEYS}
    except FileNotFoundError:
        raise _UsageError(f"{path}: no such file") from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise _UsageError(f"{path}: not an identify --json document with an estimate "
                          f"({type(exc).__name__}: {exc})") from None


def _estimate_covariance(path) -> tuple:
    """theta and its covariance from an ``identify --json`` document: the full 5 x 5 covariance
    where ``identify --category`` stored it, else the standard errors alone (diagonal)."""
    import numpy as np

    from bench import loes

    doc = json.loads(Path(path).read_text())
    est = doc["estimate"]
    try:
        theta = np.array([float(est[k]) for k in loes.PARAMS])
        stored = ((doc.get("verdict") or {}).get("level_uncertainty") or {}).get(
            "covariance_theta")
        if stored is not None:
            return theta, np.array(stored, dtype=float), "full covariance of the estimate"
        std = np.array([float(doc["std_error"][k]) for k in loes.PARAMS])
    except (KeyError, TypeError, ValueError) as exc:
        raise _UsageError(f"{path}: needs estimate and std_error of {', '.join(loes.PARAMS)} "
                          f"for the level probabilities ({type(exc).__name__}: {exc})") from None
    return theta, np.diag(std**2), ("standard errors only (the document has no covariance): "
                                    "correlations ignored")


_VERDICT_OPTIONS = {"zeta": "--zeta", "omega_rad_s": "--omega", "tau_s": "--tau",
                    "n_alpha_g_per_rad": "--n-alpha (or --airspeed)",
                    "category": "--category", "inv_t_theta2_rad_s": "inv_t_theta2_rad_s",
                    "airspeed_m_s": "--airspeed", "class": "--class", "altitude_m": "--altitude",
                    "level3_damping_min_above_20000ft": "--level3-damping-min-above-20000ft",
                    "flight_phase": "--flight-phase"}


def _level_verdict(zeta, omega, tau, inv_t, n_alpha, airspeed, category, estimate_from=None,
                   **options):
    """:func:`bench.score.compose.pitch_verdict`; a bad value is a usage error naming the
    option, or for a value of the estimate ``estimate_from`` (``"FILE:"`` of ``--estimate``, or
    the identified LOES) and the field."""
    from bench.score import compose, verdict
    from bench.score.stats import STAT_KEYS

    try:
        if n_alpha is None and not (inv_t is not None and inv_t <= 0) and (
                airspeed is None or inv_t is None):
            raise _UsageError("--n-alpha must be given (finite and > 0), or --airspeed with "
                              "1/T_theta2 (--inv-t-theta2, or --estimate FILE): n/alpha = "
                              "V / (g T_theta2)")
        return compose.pitch_verdict(zeta, omega, tau, inv_t, n_alpha, airspeed, category,
                                     **options)
    except verdict.VerdictInputError as exc:
        # the library names its parameters; say which option (or --estimate field) it was
        text = str(exc)
        for name, option in _VERDICT_OPTIONS.items():
            if text.startswith(name + " "):
                where = (f"{estimate_from} {name}" if estimate_from and name in STAT_KEYS
                         else option)
                text = f"{where}{text[len(name):]}"
                break
        raise _UsageError(text) from None


def _boundaries(args) -> tuple:
    """The user's ``--boundaries FILE`` criterion (bench.score.user_boundaries), or none."""
    if not getattr(args, "boundaries", None):
        return ()
    from bench.score import user_boundaries

    return (user_boundaries.load(args.boundaries),)


# MIL-STD-1797A 4.2.1.2's Level 3 delay limit is 0.25 s; a delay beyond 2 s (the identifiers'
# scan limit, bench.identify.base.MAX_TAU_S) is a value in the wrong unit, not a slow aircraft
MAX_PLAUSIBLE_TAU_S = 2.0


def _add_level_uncertainty(doc, theta, cov, v, airspeed) -> None:
    """Level probabilities of the verdict ``v`` (:func:`bench.score.compose.level_uncertainty`)
    into ``doc["verdict"]`` (printed by :func:`_print_estimate`)."""
    from bench.score.compose import level_uncertainty

    per_draw = doc.get("n_alpha_source", "").startswith("airspeed")  # V / (g T_theta2) per draw
    result = level_uncertainty(theta, cov, v, airspeed, per_draw)
    doc["verdict"]["level_uncertainty"] = result


# verdict options of one axis only (``--axis``): given on the other axis they are a usage error
_PITCH_VERDICT_OPTIONS = {"zeta": "--zeta", "omega": "--omega", "tau": "--tau",
                          "n_alpha": "--n-alpha", "airspeed": "--airspeed",
                          "altitude": "--altitude",
                          "level3_damping_min": "--level3-damping-min-above-20000ft",
                          "boundaries": "--boundaries", "flight_phase": "--flight-phase"}
_LATERAL_VERDICT_OPTIONS = {"t_r": ("--t-r", "t_r_s"), "tau_p": ("--tau-p", "tau_p_s"),
                            "zeta_d": ("--zeta-d", "zeta_d"),
                            "omega_d": ("--omega-d", "omega_d_rad_s"),
                            "spiral_t2": ("--spiral-t2", "spiral_t2_s"),
                            "phi_beta": ("--phi-beta", "phi_beta_ratio"),
                            "zeta_rs": ("--zeta-rs", "zeta_rs"),
                            "omega_rs": ("--omega-rs", "omega_rs_rad_s")}


def _wrong_axis_options(args) -> None:
    if args.axis == "lateral":
        given = [flag for dest, flag in _PITCH_VERDICT_OPTIONS.items()
                 if getattr(args, dest) is not None]
        other = "pitch"
    else:
        given = [flag for dest, (flag, _) in _LATERAL_VERDICT_OPTIONS.items()
                 if getattr(args, dest) is not None]
        given += ["--co-ga"] if args.co_ga else []
        other = "lateral"
    if given:
        raise _UsageError(f"{', '.join(given)}: {other}-axis option(s); give --axis {other} or "
                          f"leave them out (--axis is {args.axis})")


def _cmd_verdict_lateral(args) -> int:
    """``verdict --axis lateral``: :func:`bench.score.lateral.lateral_verdict`."""
    from bench.score.lateral import lateral_verdict
    from bench.score.verdict import VerdictInputError

    values = {name: getattr(args, dest) for dest, (_, name) in _LATERAL_VERDICT_OPTIONS.items()}
    if args.estimate:
        est = _lateral_estimate_values(args.estimate)
        values.update({k: v for k, v in est.items() if values.get(k) is None})
    if all(value is None for value in values.values()):
        raise _UsageError("--axis lateral: give at least one of --t-r, --tau-p, --zeta-d with "
                          "--omega-d, --spiral-t2 (or --estimate FILE)")
    try:
        v = lateral_verdict(args.category, args.aircraft_class,
                            combat_or_ground_attack=args.co_ga, **values)
    except VerdictInputError as exc:
        # the library names its parameters; say which option each one is
        text = str(exc)
        if text.startswith("class "):
            text = "--class" + text[len("class"):]
        for flag, name in _LATERAL_VERDICT_OPTIONS.values():
            text = re.sub(rf"\b{name}\b", flag, text)
        raise _UsageError(text) from None
    doc = v.to_dict()
    if args.json:
        _emit_json(doc, args.json)
    if args.json != "-":
        print(f"category {doc['category']}, Class {doc['class']}: Level {doc['level']} overall "
              "(lateral-directional)")
        if doc["reason"]:
            print(f"  worse than Level 3: {doc['reason_text']}")
        for name, level in doc["criteria"].items():
            r = doc["levels"][name]
            m = "" if r["margin"] is None else f", margin {r['margin']:+.3g} {r['margin_unit']}"
            print(f"  {name:22s} Level {level}{m}  [{r['source']}]")
    return 0


def _lateral_estimate_values(path) -> dict:
    """The lateral LOES values (t_r_s, tau_p_s, zeta_d, omega_d_rad_s) an ``identify --json``
    document's estimate holds; at least one of them."""
    from bench.score.lateral import INPUTS

    try:
        est = json.loads(Path(path).read_text())["estimate"]
        values = {k: float(est[k]) for k in INPUTS if k in est and est[k] is not None}
    except FileNotFoundError:
        raise _UsageError(f"{path}: no such file") from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise _UsageError(f"{path}: not an identify --json document with an estimate "
                          f"({type(exc).__name__}: {exc})") from None
    if not values:
        raise _UsageError(f"{path}: estimate: holds none of {', '.join(INPUTS[:4])} (a "
                          "lateral LOES, e.g. --form p); for a pitch LOES use --axis pitch")
    return values


def cmd_verdict(args) -> int:
    _wrong_axis_options(args)
    if args.axis == "lateral":
        return _cmd_verdict_lateral(args)
    zeta, omega, tau, inv_t = args.zeta, args.omega, args.tau, args.inv_t_theta2
    if args.estimate:
        est = _estimate_values(args.estimate)
        zeta, omega, tau = est["zeta"], est["omega_rad_s"], est["tau_s"]
        inv_t = est["inv_t_theta2_rad_s"]
    missing = [name for name, v in (("--zeta", zeta), ("--omega", omega), ("--tau", tau))
               if v is None]
    if missing:
        raise _UsageError(f"{', '.join(missing)}: required (or give --estimate FILE)")
    if tau > MAX_PLAUSIBLE_TAU_S:
        where = f"{args.estimate}: tau_s" if args.estimate else "--tau"
        raise _UsageError(f"{where} {tau:g}: above {MAX_PLAUSIBLE_TAU_S:g} s, no aircraft's "
                          f"equivalent delay; tau is in seconds (did you mean {tau / 1000:g} s?)")
    from bench.score import compose

    extra = _boundaries(args)
    inv_t_loes = inv_t if args.estimate else args.inv_t_theta2
    pitch = compose.loes_pitch_criteria(zeta, omega, tau, inv_t_loes, args.category)
    v = _level_verdict(zeta, omega, tau, inv_t, args.n_alpha, args.airspeed, args.category,
                       f"{args.estimate}:" if args.estimate else None,
                       aircraft_class=args.aircraft_class, altitude_m=args.altitude,
                       level3_damping_min_above_20000ft=args.level3_damping_min,
                       flight_phase=args.flight_phase, extra_criteria=extra,
                       extra_inputs={**compose.bandwidth_inputs(pitch),
                                     **({"inv_t_theta2_rad_s": inv_t_loes}
                                        if inv_t is None and inv_t_loes is not None else {})})
    doc = v.to_dict()
    doc["pitch_criteria"] = pitch
    if args.estimate:
        from bench.score.level_uncertainty import format_lines, level_probabilities

        theta, cov, how = _estimate_covariance(args.estimate)
        fc = {"category": v.category, "class": v.aircraft_class, "airspeed_m_s": args.airspeed,
              "n_alpha_g_per_rad": args.n_alpha}
        result = level_probabilities(theta, cov, fc)
        result["covariance"] = how
        doc["level_uncertainty"] = result
    if args.json:
        _emit_json(doc, args.json)
    if args.json != "-" and args.estimate:
        for line in format_lines(doc["level_uncertainty"]):
            print(line)
        print(f"  ({doc['level_uncertainty']['covariance']})")
    if args.json != "-":
        cls = f", Class {doc['class']}" if doc["class"] else ""
        lines = compose.verdict_lines(doc)  # disagreements and boundary cases first
        first = [line for line in lines if not line.startswith(" ")]
        print("\n".join([*first, f"category {doc['category']}{cls}: Level {doc['level']} "
                                  f"overall ({doc['phase']})"]))
        if doc["reason"]:
            print(f"  worse than Level 3: {doc['reason_text']} {doc['reason_value']}")
        for line in lines[len(first):]:
            print(line)
        if doc["altitude_note_applied"]:
            print("  Table IV altitude note applied: Level 3 damping minimum "
                  f"{args.level3_damping_min:g} above 20 000 ft (procuring activity's approval)")
        _print_pitch_criteria(doc["pitch_criteria"])
    return 0


def cmd_tune(args) -> int:
    from bench.design.tune import format_table, tune

    for flag, value in (("--max-duration", args.max_duration),
                        ("--max-amplitude", args.max_amplitude),
                        ("--max-limit-fraction", args.max_limit_fraction),
                        ("--max-q", args.max_q), ("--max-theta", args.max_theta),
                        ("--max-alpha", args.max_alpha), ("--max-nz", args.max_nz)):
        if value is not None and not value > 0:
            raise _UsageError(f"{flag}: must be positive, got {value}")
    if args.out:
        out = Path(args.out)
    else:
        from bench import scenario

        out = _default_out(scenario.load(args.scenario).name, "tune")
    doc = tune(args.scenario, args.vary, objective=args.objective,
               max_duration_s=args.max_duration, max_amplitude=args.max_amplitude,
               max_limit_fraction=args.max_limit_fraction, mc_seeds=args.mc_seeds,
               top=args.top, out_dir=out, noise_model=args.noise_model,
               equal_energy=args.equal_energy, log=_log, scaling=args.scaling,
               max_q=args.max_q, max_theta=args.max_theta, max_alpha=args.max_alpha,
               max_nz=args.max_nz)
    table = format_table(doc, more_in=doc["outputs"]["table"])
    print(table, file=sys.stderr if args.json == "-" else sys.stdout)
    if args.json:
        _emit_json(doc, args.json)
    outputs = doc.get("outputs", {})
    if doc.get("best") is None:
        _log(f"tune: no candidate meets the constraints (the table says why for each); plot "
             f"{outputs.get('plot')}, no tuned scenario written")
    else:
        _log(f"tune: plot {outputs.get('plot')}, tuned scenario {outputs.get('scenario')}")
    best = doc.get("best") or {}
    for key, value in best.items():
        values = [c["params"][key] for c in doc.get("candidates", []) if key in c["params"]]
        if len(set(values)) > 2 and value in (min(values), max(values)):
            _log(f"tune: warning: the best {key} = {value} is on the edge of the grid "
                 f"[{min(values)}, {max(values)}]; the optimum may lie outside it")
    return 0 if doc.get("best") is not None else 1


def cmd_check(args) -> int:
    from bench.study import gate

    result = gate.load_result(args.result)
    base_path = Path(args.baseline)
    if args.update or not base_path.exists():
        base_path.parent.mkdir(parents=True, exist_ok=True)
        _emit_json(gate.baseline_document(result, args.quantity), str(base_path))
        if args.update:
            _log(f"check: baseline {base_path} rewritten from {args.result}")
            return 0
        _log(f"check: no baseline at {base_path}; created it from {args.result}. The gate fails "
             "until the new baseline is reviewed and committed (or pass --update).")
        return 1
    baseline = gate.load_baseline(base_path)
    found = gate.assess(result, baseline, str(base_path), alpha=args.alpha,
                        allow_fewer_seeds=args.allow_fewer_seeds, quantities=args.quantity,
                        margin=args.margin)
    rows = found["rows"]
    bad = [r for r in rows if r["verdict"] in ("worse", "new failure", "missing")]
    text = sys.stderr if args.json == "-" else sys.stdout
    print(gate.format_table(rows), file=text)
    print(gate.format_sensitivity(found), file=text)
    need = gate.seeds_needed(found, args.seeds_for) if args.seeds_for else None
    if need is not None:
        print(gate.format_seeds_needed(need, args.seeds_for, found), file=text)
    if args.json:
        _emit_json({"schema_version": 1, "baseline": str(base_path), "passed": not bad,
                    "rows": rows, "sensitivity": found["sensitivity"],
                    "pairing": found["pairing"], "figures": found["figures"],
                    **({"seeds_for": {"std_ratio": args.seeds_for, "seeds": need}}
                       if need is not None else {})}, args.json)
    print(f"regression gate: {len(bad)} worse / {sum(r['verdict'] == 'better' for r in rows)} "
          f"better / {len(rows)} compared -> {'FAIL' if bad else 'pass'}", file=text)
    return 1 if bad else 0


def cmd_perf(args) -> int:
    from bench.tools.perf import run_perf

    res = run_perf(Path(args.out), seeds=args.seeds, quick=args.quick)
    _log(f"perf: wrote {args.out}")
    if args.json:
        _emit_json(res, args.json)
    return 0


def cmd_report(args) -> int:
    from bench.report import tables as report
    from bench.report.plotting import DEFAULT_FORMATS, FORMATS, figure_formats
    from bench.study.results import result_document
    from bench.study.store import Store

    with Store.open_existing(Path(args.results)) as store, \
            figure_formats(FORMATS if args.svg else DEFAULT_FORMATS):
        out = Path(args.results) if Path(args.results).is_dir() else Path(args.results).parent
        doc = result_document(store)
        written = report.write_report(store, out, doc)
    _log("report: " + ", ".join(str(p) for p in written))
    return 0


EXPORT_FORMATS = ("csv", "json")


def _export_format(args) -> str:
    """``--format``, else ``--to``'s extension, else csv; a format the extension contradicts is
    a usage error."""
    suffix = Path(args.to).suffix.lower().lstrip(".") if args.to != "-" else ""
    if args.format and suffix and suffix != args.format:
        raise _UsageError(f"--format {args.format}: --to {args.to} has the extension .{suffix}; "
                          "give one that agrees")
    if args.format:
        return args.format
    if suffix and suffix not in EXPORT_FORMATS:
        raise _UsageError(f"--to {args.to}: extension .{suffix} is not one of "
                          f"{', '.join(EXPORT_FORMATS)}; give --format")
    return suffix or "csv"


def cmd_compare(args) -> int:
    from bench.report.blocks import Heading, Image, to_markdown
    from bench.report.league import league, league_blocks, ranking_blocks
    from bench.study.store import Store

    with Store.open_existing(Path(args.results)) as store:
        table = league(store)
    if not table["groups"]:
        raise _UsageError(f"{args.results}: no case was run with more than one method "
                          "(identify.method in [matrix])")
    if args.json:
        _emit_json(table, args.json)
    if args.json != "-":  # the answer first; the tables behind it with --full
        blocks = [Heading(1, f"{table['scenario']}: method comparison"), *ranking_blocks(table)]
        if args.full:
            blocks += [b for b in league_blocks(table) if not isinstance(b, Image)]
        sys.stdout.write(to_markdown(blocks))
        if not args.full:
            print("\nEvery method's bias, std, RMSE, error-bar ratio and coverage per case, and "
                  "every difference: loes-bench compare --full (or --json FILE).")
    return 0


def cmd_export(args) -> int:
    from bench.study.results import result_document, study_runs
    from bench.study.store import Store

    fmt = _export_format(args)
    with Store.open_existing(Path(args.results)) as store:
        runs = study_runs(store)
        if fmt == "json":
            _emit_json({"schema_version": 1, "meta": store.meta(), "cases": store.cases(),
                        "runs": runs, "result": result_document(store)},
                       args.to)
            return 0
        params = {c["case_index"]: c["params"] for c in store.cases()}
        rows = []
        for r in runs:
            row = {"case_index": r["case_index"], "run_index": r["run_index"],
                   **params.get(r["case_index"], {}),
                   "method": r["method"], "converged": r["converged"],
                   "accepted": r["accepted"], "refusal": r["refusal"], "reason": r["reason"],
                   "cost": r["cost"], "iterations": r["iterations"], "seconds": r["seconds"]}
            row.update({f"est_{k}": v for k, v in r["estimate"].items()})
            row.update({f"se_{k}": v for k, v in r["std_error"].items()})
            rows.append(row)
    import csv
    import io

    buf = io.StringIO()
    fields = list(dict.fromkeys(k for r in rows for k in r))
    w = csv.DictWriter(buf, fieldnames=fields)
    w.writeheader()
    w.writerows(rows)
    if args.to == "-":
        sys.stdout.write(buf.getvalue())
    else:
        _write_text(args.to, buf.getvalue())
    return 0


def _gate_alpha(name: str = "ALPHA") -> float:
    from bench.study import gate

    return getattr(gate, name)


class _DefaultsShown(argparse.HelpFormatter):
    """Every option's default in its help, unless the help states it already."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if ("default" in text or default in (None, False, argparse.SUPPRESS)
                or not action.option_strings):
            return text
        shown = " ".join(map(str, default)) if isinstance(default, (list, tuple)) else default
        return f"{text} (default {shown})"


class _Parser(argparse.ArgumentParser):
    """argparse with the bench's error form: one line naming the command and the rule, exit 2
    (argparse's own prints the whole usage block first); defaults shown in ``--help``."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _DefaultsShown)
        super().__init__(*args, **kwargs)

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _parser(with_settings: bool = False) -> argparse.ArgumentParser:
    """The command line; ``with_settings`` adds the identify command's options of every
    registered identifier's settings (which loads the identifiers)."""
    p = _Parser(prog="loes-bench", description=" ".join(__doc__.split("\n\n")[0].split()))
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a scenario: cases x seeds, scored against truth")
    r.add_argument("scenario")
    r.add_argument("--seeds", type=int, help="Monte Carlo runs per case (overrides the file)")
    r.add_argument("--out", help="output folder (default results/<scenario name>, git-ignored)")
    r.add_argument("--json", metavar="FILE|-", help="write the result document ('-': stdout)")
    r.add_argument("--workers", type=int, help="processes (default: all cores)")
    r.add_argument("--dask", metavar="ADDRESS",
                   help="run on a Dask distributed scheduler, e.g. tcp://head:8786")
    r.add_argument("--resume", action="store_true", help="continue a study in --out")
    r.add_argument("--fresh", action="store_true", help="discard the results in --out first")
    r.add_argument("--allow-failures", action="store_true",
                   help="exit 0 even when runs failed in the plant or by a bug of the "
                        "identifier (default: exit 1; failed runs are listed per case)")
    r.add_argument("--svg", action="store_true", help="every figure as SVG too (default PNG)")
    r.set_defaults(func=cmd_run)

    i = sub.add_parser("identify", help="identify the LOES of a flight record (.csv, .mat, "
                       ".h5/.hdf5, .ulg)")
    i.add_argument("data")
    i.add_argument("--time", help="time column, variable or dataset (s); ULog: the topics' "
                   "own time stamps unless a field is named")
    i.add_argument("--input", required=True,
                   help="input column, variable, dataset path or ULog topic.field[i]")
    i.add_argument("--output", required=True, action="append", metavar="COL",
                   help="output, named as --input; repeat it for a form of several outputs "
                        "(--form q+nz: --output q --output nz, in the form's order)")
    i.add_argument("--window", nargs="+", metavar="T",
                   help="T0 T1: cut [T0, T1] s out of the record; auto: every excited "
                        "segment, each identified on its own")
    i.add_argument("--rate", type=float, metavar="HZ",
                   help="rate of the uniform grid (default: the channels' own, or the lowest "
                        "of input and output)")
    i.add_argument("--input-scale", type=float, default=1.0, metavar="K",
                   help="factor on the input (e.g. -1 for a stick positive nose down)")
    i.add_argument("--output-unit", metavar="UNIT", action="append",
                   help="unit of the output samples, converted: deg/s, deg, g, m/s^2, ... "
                        "(default: the unit the file states; an error when it disagrees); "
                        "repeat it for several --output, in their order")
    i.add_argument("--accel-axis", choices=("nz", "az"), default="nz",
                   help="convention of accelerometer outputs (unit g) and --nz: nz, load "
                        "factor positive up (default); az, body z positive down (nz = -az)")
    i.add_argument("--accel-station", type=float, metavar="M",
                   help="accelerometer's distance ahead of the c.g. (m): corrected to the c.g. "
                        "with the pitch acceleration (default: unknown, not corrected)")
    i.add_argument("--airspeed-column", metavar="COL",
                   help="true airspeed column (m/s): its mean is V for the n/alpha ties "
                        "(V/g x 1/T_theta2) and the verdict's --airspeed")
    i.add_argument("--method", default=_default_method(), choices=_methods(),
                   help="identifier (loes-bench list shows each with its settings)")
    i.add_argument("--hold", default="none", choices=_record_choices("HOLDS"),
                   help="how the input samples were applied (default none: recorded data)")
    i.add_argument("--remove-offset", default="none", choices=_record_choices("OFFSETS"),
                   help="initial: subtract the first 0.5 s means (trim) from input and output")
    i.add_argument("--json", metavar="FILE|-")
    i.add_argument("--report", metavar="DIR",
                   help="write identify.md, identify.html (plots embedded), identify.json and "
                        "plots of the fit (time and frequency domain) into DIR")
    i.add_argument("--allow-failed", action="store_true",
                   help="exit 0 even when the fit did not converge or is unstable (default: "
                        "exit 1 with the reason)")
    i.add_argument("--category", choices=_categories(),
                   help="flight-phase category: add the MIL-STD-1797A levels of the LOES")
    i.add_argument("--class", dest="aircraft_class", choices=_classes(),
                   help="aircraft class (MIL-F-8785C 3.1.1): required with --category C")
    i.add_argument("--n-alpha", type=float, help="g/rad, for CAP (with --category)")
    i.add_argument("--airspeed", type=float,
                   help="m/s: n/alpha = V / (g T_theta2) from the LOES (with --category)")
    i.add_argument("--nz", metavar="COL", help="normal load factor column (g): with --alpha, "
                   "n/alpha for CAP is measured from the record (with --category)")
    i.add_argument("--alpha", metavar="COL", help="angle-of-attack column, see --alpha-unit")
    i.add_argument("--alpha-unit", choices=("rad", "deg"), default="rad",
                   help="unit of the --alpha column")
    i.add_argument("--boundaries", metavar="FILE",
                   help="TOML Level boundaries of a criterion the bench ships none for (e.g. "
                        "the bandwidth figure), labelled with the file's source (with --category)")
    if with_settings:
        _add_setting_options(i)
    i.set_defaults(func=cmd_identify)

    wa = sub.add_parser("watch", parents=[i], add_help=False, conflict_handler="resolve",
                        help="identify while the record grows: the LOES, its error bars, its "
                             "Level and the stop rule every update (DATA '-': CSV on stdin)")
    wa.add_argument("--speed", default="1", metavar="X|max",
                    help="replay at X times real time, or max: as fast as it goes")
    wa.add_argument("--every", type=float, metavar="S", help="update interval, s (default 0.5)")
    wa.add_argument("--target", action="append", metavar="QTY=SE",
                    help="stop rule: standard error target, e.g. zeta=0.03, omega_rad_s=5%% "
                         "(repeat; default: from the category's Level boundaries)")
    wa.add_argument("--level-probability", type=float, metavar="P",
                    help="stop rule with --category: the Level at the estimate at least this "
                         "probable (default 0.95)")
    wa.add_argument("--stable", type=int, metavar="N",
                    help="stop rule: the estimate within 1 se over the last N updates (default 4)")
    wa.add_argument("--draws", type=int, metavar="N",
                    help="Level Monte Carlo draws per update (default 200)")
    wa.set_defaults(func=cmd_watch)

    t = sub.add_parser("truth", help="the LOES truth of a scenario's plant(s)")
    t.add_argument("scenario")
    t.add_argument("--json", metavar="FILE|-")
    t.set_defaults(func=cmd_truth)

    v = sub.add_parser("validate", help="check scenario files")
    v.add_argument("scenarios", nargs="+")
    v.set_defaults(func=cmd_validate)

    ls = sub.add_parser("list", help="identifiers, inputs, plant kinds, scenarios")
    ls.set_defaults(func=cmd_list)

    vd = sub.add_parser("verdict", help="MIL-STD-1797A levels of a LOES: short-term pitch "
                        "(default) or lateral-directional (--axis lateral)")
    vd.add_argument("--axis", choices=("pitch", "lateral"), default="pitch",
                    help="pitch: --zeta --omega --tau (MIL-STD-1797A 4.2.1.2); lateral: any of "
                         "--t-r --tau-p --zeta-d/--omega-d --spiral-t2 (MIL-F-8785C 3.3.1, "
                         "3.5.3), --class required")
    vd.add_argument("--zeta", type=float)
    vd.add_argument("--omega", type=float, help="rad/s")
    vd.add_argument("--tau", type=float, help="s")
    vd.add_argument("--estimate", metavar="FILE",
                    help="take zeta, omega, tau, 1/T_theta2 from an identify --json document")
    vd.add_argument("--inv-t-theta2", type=float, metavar="RAD_S",
                    help="1/T_theta2 of the LOES, rad/s, for the bandwidth and dropback beside "
                         "the verdict (--estimate gives its own)")
    vd.add_argument("--n-alpha", type=float, help="g/rad")
    vd.add_argument("--airspeed", type=float,
                    help="m/s: n/alpha = V / (g T_theta2) with --estimate's 1/T_theta2")
    vd.add_argument("--category", required=True, choices=_categories(),
                    help="flight-phase category A, B or C (no default)")
    vd.add_argument("--class", dest="aircraft_class", choices=_classes(),
                    help="aircraft class (MIL-F-8785C 3.1.1): required with --category C")
    vd.add_argument("--boundaries", metavar="FILE",
                    help="TOML Level boundaries of a criterion the bench ships none for (e.g. "
                         "the bandwidth / phase-delay figure), labelled with the file's source")
    vd.add_argument("--flight-phase", metavar="PHASE",
                    help="MIL-F-8785C 1.5 flight phase (CO, GA, PA ...), named beside the "
                         "category")
    vd.add_argument("--altitude", type=float, metavar="M",
                    help="altitude, m (for --level3-damping-min-above-20000ft)")
    vd.add_argument("--level3-damping-min-above-20000ft", type=float, metavar="ZETA",
                    dest="level3_damping_min",
                    help="MIL-F-8785C Table IV note: the reduced Level 3 damping minimum the "
                         "procuring activity approved, applied above 20 000 ft (6096 m) only; "
                         "default: not applied")
    vd.add_argument("--t-r", type=float, metavar="S",
                    help="lateral: roll-mode time constant T_R, s (MIL-F-8785C Table VII)")
    vd.add_argument("--tau-p", type=float, metavar="S",
                    help="lateral: equivalent roll time delay, s (MIL-F-8785C 3.5.3)")
    vd.add_argument("--zeta-d", type=float, metavar="Z",
                    help="lateral: Dutch roll damping ratio, with --omega-d (Table VI)")
    vd.add_argument("--omega-d", type=float, metavar="RAD_S",
                    help="lateral: Dutch roll natural frequency, rad/s, with --zeta-d")
    vd.add_argument("--spiral-t2", type=float, metavar="S",
                    help="lateral: spiral time to double amplitude, s; 'inf' for a stable "
                         "spiral (Table VIII)")
    vd.add_argument("--phi-beta", type=float, metavar="RATIO",
                    help="lateral: |phi/beta|_d of the Dutch roll; above omega_d^2 |phi/beta| = "
                         "20 it raises the zeta_d omega_d minimum (MIL-F-8785C 3.3.1.1)")
    vd.add_argument("--zeta-rs", type=float, metavar="Z",
                    help="lateral: coupled roll-spiral damping ratio, with --omega-rs "
                         "(MIL-F-8785C 3.3.1.4: zeta_RS omega_RS)")
    vd.add_argument("--omega-rs", type=float, metavar="RAD_S",
                    help="lateral: coupled roll-spiral frequency, rad/s, with --zeta-rs")
    vd.add_argument("--co-ga", action="store_true",
                    help="lateral: Category A combat (CO) or ground attack (GA) of a Class IV "
                         "airplane: Table VI's zeta_d >= 0.4 row")
    vd.add_argument("--json", metavar="FILE|-")
    vd.set_defaults(func=cmd_verdict)

    tu = sub.add_parser("tune", help="choose an excitation input before flight test")
    tu.add_argument("scenario")
    tu.add_argument("--vary", action="append", required=True, metavar="KEY=LO:HI:STEP",
                    help="a dotted input/record key and its grid, e.g. input.pulse_s=0.5:3:0.25")
    tu.add_argument("--objective", default="relative-error",
                    help="relative-error[:zeta=W,omega=W,tau=W] | relative-std[:...] | "
                         "level-probability")
    tu.add_argument("--max-duration", type=float, metavar="S",
                    help="constraint: record length (the manoeuvre and its free response), s")
    tu.add_argument("--max-amplitude", type=float, metavar="A",
                    help="limit: stick (input peak); default under --scaling limits: the "
                         "scenario input's")
    tu.add_argument("--max-q", type=float, metavar="Q",
                    help="limit: peak pitch-rate excursion, output units; default as above")
    tu.add_argument("--max-theta", type=float, metavar="TH",
                    help="limit: peak pitch-attitude excursion (integral of q), output units "
                         "x s; default as above")
    tu.add_argument("--max-alpha", type=float, metavar="RAD",
                    help="limit: peak alpha excursion, rad (plants recording alpha: JSBSim, "
                         "FMU with an alpha channel); default as above")
    tu.add_argument("--max-nz", type=float, metavar="G",
                    help="limit: peak nz excursion, g (plants recording nz); default as above")
    tu.add_argument("--scaling", choices=("limits", "energy", "none"),
                    help="candidate amplitude: limits = the largest the limits allow (default), "
                         "energy = the scenario input's RMS, none = as given (limits then "
                         "only those given, as constraints)")
    tu.add_argument("--max-limit-fraction", type=float, metavar="F",
                    help="constraint: fraction of samples on an actuator limit")
    tu.add_argument("--mc-seeds", type=int, default=50, help="Monte Carlo check of the best")
    tu.add_argument("--top", type=int, default=3, help="how many candidates get the check")
    tu.add_argument("--noise-model", default="absolute", choices=("absolute", "relative"),
                    help="absolute = sensor noise fixed in output units at the scenario "
                         "input's own noise std (default); relative = level x each "
                         "candidate's own output RMS")
    tu.add_argument("--equal-energy", action="store_true",
                    help="same as --scaling energy: every candidate at the scenario input's "
                         "energy")
    tu.add_argument("--out", help="folder for the plot and the tuned scenario (default "
                    "results/tune/<scenario name>, git-ignored)")
    tu.add_argument("--json", metavar="FILE|-")
    tu.set_defaults(func=cmd_tune)

    ck = sub.add_parser("check", help="regression gate: a result against a baseline")
    ck.add_argument("result", help="a run --json document or a study folder")
    ck.add_argument("--baseline", required=True)
    ck.add_argument("--update", action="store_true", help="rewrite the baseline from the result")
    ck.add_argument("--alpha", type=float, default=_gate_alpha(),
                    help="false-alarm probability of the whole gate (Holm over its figures)")
    ck.add_argument("--margin", type=float, default=_gate_alpha("MARGIN"),
                    help="practical margin: a paired std ratio's 99 %% bound must pass it")
    ck.add_argument("--quantity", action="append", metavar="NAME",
                    help="compare only this quantity (repeatable; default every quantity of "
                         "the baseline's cases)")
    ck.add_argument("--seeds-for", type=float, metavar="RATIO",
                    help="also say how many seeds a baseline needs to flag this std ratio "
                         "with 80 %% power")
    ck.add_argument("--allow-fewer-seeds", action="store_true",
                    help="compare a result with fewer seeds than its baseline (wider tolerances)")
    ck.add_argument("--json", metavar="FILE|-")
    ck.set_defaults(func=cmd_check)

    pf = sub.add_parser("perf", help="benchmarks -> reports/perf.md")
    pf.add_argument("--out", default="reports/perf.md", help="the benchmark report")
    pf.add_argument("--seeds", type=int, default=100, help="seeds of the table2 study timing")
    pf.add_argument("--quick", action="store_true", help="fewer repeats, no plant benchmarks")
    pf.add_argument("--json", metavar="FILE|-")
    pf.set_defaults(func=cmd_perf)

    rp = sub.add_parser("report", help="rebuild a study's report from its store")
    rp.add_argument("results", help="a study folder (or its results.sqlite)")
    rp.add_argument("--svg", action="store_true", help="every figure as SVG too (default PNG)")
    rp.set_defaults(func=cmd_report)

    cp = sub.add_parser("compare", help="league table of a study's methods")
    cp.add_argument("results", help="a study folder (or its results.sqlite)")
    cp.add_argument("--json", metavar="FILE|-", help="write the league document ('-': stdout)")
    cp.add_argument("--full", action="store_true",
                    help="after the ranking, every method's full table and the differences")
    cp.set_defaults(func=cmd_compare)

    ex = sub.add_parser("export", help="a study's runs as CSV or JSON")
    ex.add_argument("results", help="a study folder (or its results.sqlite)")
    ex.add_argument("--format", choices=EXPORT_FORMATS,
                    help="csv or json (default: from --to's extension, else csv)")
    ex.add_argument("--to", default="-", help="file, or '-' for stdout")
    ex.set_defaults(func=cmd_export)
    return p


def _record_choices(name):
    from bench import record

    return getattr(record, name)


def _methods():
    from bench.identify import REGISTRY

    return tuple(REGISTRY) or None  # none registered: _identify_settings says why


def _default_method():
    from bench.identify import DEFAULT_METHOD

    return DEFAULT_METHOD


def _categories():
    from bench.checks import CATEGORIES

    return CATEGORIES


def _classes():
    from bench.checks import CLASSES

    return CLASSES


_SETTING_OPTIONS: dict = {}  # setting name -> its first declaration (the option's type)
_SETTING_OWNERS: dict = {}  # method -> its own settings


def _setting_dest(name: str) -> str:
    return f"setting_{name}"


def _add_setting_options(parser):
    """One option per declared setting: the common ones, then each method's own (an option
    given for another method is refused in ``_identify_settings``). Options default to None so
    that the method's own default applies; a broken identifier contributes none (using it is
    the error)."""
    from bench import identify
    from bench.errors import PluginError
    from bench.identify.base import COMMON_SETTINGS

    _SETTING_OPTIONS.clear()
    _SETTING_OWNERS.clear()
    groups = [("settings of every identifier", COMMON_SETTINGS)]
    for name in identify.REGISTRY:
        try:
            own = identify.info(name).settings
        except PluginError:
            continue
        _SETTING_OWNERS[name] = {p.name for p in own}
        groups.append((f"settings of {name}", own))
    for title, params in groups:
        group = parser.add_argument_group(title)
        for p in params:
            if p.name not in _SETTING_OPTIONS and p.type not in (list, dict):
                _SETTING_OPTIONS[p.name] = p
                default = p.command_default
                shown = " ".join(map(str, default)) if isinstance(default, tuple) else default
                unit = f", {p.unit}" if p.unit else ""
                group.add_argument(p.flag, dest=_setting_dest(p.name), default=None,
                                   help=f"{p.doc}{unit} (default {shown})", **_option_kind(p))


def _option_kind(p) -> dict:
    from bench.checks import BAND

    if p.type is BAND:
        return {"nargs": 2, "type": float, "metavar": ("LO", "HI")}
    if p.type is bool:
        return {"action": argparse.BooleanOptionalAction}
    metavar = "|".join(str(c) for c in p.choices) if p.choices else p.name.upper()
    return {"type": p.type, "metavar": metavar}


def _single_threaded_blas():
    """One BLAS thread per process (before numpy loads): identifications are small linear
    algebra, studies parallelise over processes, and threads would only oversubscribe the cores.
    A value the user set is kept."""
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def main(argv=None) -> int:
    started = time.perf_counter()  # a command's "done in" counts from here
    if "numpy" not in sys.modules:
        _single_threaded_blas()
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    command = next((a for a in argv if not a.startswith("-")), None)
    args = _parser(with_settings=command in ("identify", "watch")).parse_args(argv)
    args.started_s = started
    try:
        for attr, option in (("json", "--json"), ("to", "--to")):
            _check_output(getattr(args, attr, None), option)
        if args.command == "perf":
            _check_output(args.out, "--out")
        elif args.command in ("run", "tune"):
            _check_output(args.out, "--out", folder=True)
        elif args.command == "identify":
            _check_output(args.report, "--report", folder=True)
        return args.func(args)
    except BenchError as exc:
        for line in str(exc).splitlines() or [type(exc).__name__]:
            print(f"loes-bench {args.command}: {line}", file=sys.stderr)
        return 2
    except _IdentifierBug as exc:  # a bug keeps its traceback (STYLE.md), exit 1
        import traceback

        traceback.print_exception(exc.__cause__, file=sys.stderr)
        print(f"loes-bench {args.command}: {exc}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # e.g. piped into head
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print(f"loes-bench {args.command}: interrupted; finished runs are kept "
              "(continue with --resume)", file=sys.stderr)
        return 130
