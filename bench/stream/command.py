"""The ``watch`` command's work: its options checked, the samples chosen, the loop run, the
lines written (the command line itself stays in :mod:`bench.cli`)."""

from __future__ import annotations

import math
import sys

from bench.errors import BenchError
from bench.identify.streaming import streaming_refusal
from bench.stream import stop
from bench.stream.watch import clock_for, csv_samples, record_samples, watch, write_stream

__all__ = ["check_options", "run", "flight_condition", "stop_rule"]


def _positive(option, value, integer=False):
    if value is None:
        return
    ok = math.isfinite(value) and value > 0 and (not integer or value == int(value))
    if not ok:
        kind = "a positive whole number" if integer else "a positive number"
        raise BenchError(f"{option}: must be {kind}, got {value!r}")


def check_options(args) -> None:
    """Every ``watch`` option against its rule, one line each (:class:`BenchError`)."""
    if args.speed != "max":
        try:
            speed = float(args.speed)
        except ValueError:
            raise BenchError(f"--speed: give a positive number or max, got "
                             f"{args.speed!r}") from None
        _positive("--speed", speed)
    _positive("--every", args.every)
    _positive("--draws", args.draws, integer=True)
    _positive("--stable", args.stable, integer=True)
    if args.draws is not None and args.draws < 10:
        raise BenchError(f"--draws: at least 10 draws, got {args.draws}")
    p = args.level_probability
    if p is not None and not (0.0 < p < 1.0):
        raise BenchError(f"--level-probability: must be between 0 and 1, got {p!r}")
    if p is not None and args.category is None:
        raise BenchError("--level-probability: the Level needs a flight condition: give "
                         "--category too")
    for target in args.target or ():
        stop.parse_target(target)
    refusal = streaming_refusal(args.method, getattr(args, "setting_form", None) or "q")
    if refusal:
        raise BenchError(f"--method {args.method}: {refusal}")
    for option, given in (("--report", args.report), ("--nz", args.nz),
                          ("--boundaries", args.boundaries)):
        if given is not None:
            raise BenchError(f"{option}: not for watch (the batch identify's; watch takes "
                             "n/alpha from --n-alpha or --airspeed)")
    if args.window is not None and args.window == ["auto"]:
        raise BenchError("--window auto: watch replays one record; give --window T0 T1")
    if args.category is not None and args.n_alpha is None and args.airspeed is None:
        raise BenchError("--category: the Level needs n/alpha: give --n-alpha or --airspeed")
    if args.category is None and (args.n_alpha is not None or args.airspeed is not None):
        raise BenchError("--n-alpha and --airspeed are for the Level: give --category too")
    if len(args.output) != 1:
        raise BenchError("--output: watch fits the form q, one output")
    if args.data == "-" and args.time is None:
        raise BenchError("--time: name the time column of the CSV lines on standard input")
    if args.data == "-" and args.output_unit is not None:
        raise BenchError("--output-unit: not for standard input (give the samples in the "
                         "unit wanted)")


def flight_condition(args) -> dict | None:
    """The Level's flight condition from the options, or None without ``--category``."""
    if args.category is None:
        return None
    return {"category": args.category, "class": args.aircraft_class,
            "n_alpha_g_per_rad": args.n_alpha, "airspeed_m_s": args.airspeed}


def stop_rule(args) -> stop.StopRule:
    """The stop rule of the options: ``--target`` (else the category's defaults),
    ``--level-probability`` (with a category; default :data:`stop.LEVEL_PROBABILITY`),
    ``--stable``."""
    targets = {}
    for text in args.target or ():
        name, value, relative = stop.parse_target(text)
        targets[name] = (value, relative)
    level_p = None
    if args.category is not None:
        level_p = args.level_probability or stop.LEVEL_PROBABILITY
    return stop.StopRule(targets or stop.default_targets(args.category or "A"), level_p,
                         args.stable or stop.STABLE_UPDATES)


def run(args, settings, records) -> int:
    """Run ``watch`` (``records``: the file's records as ``identify`` reads them, or None for
    standard input); exit code 0, or 1 when the stream stopped at a bad sample."""
    from bench.stream.watch import LEVEL_DRAWS

    band = settings.band_rad_s
    if records is None:
        samples = csv_samples(sys.stdin, args.time, args.input, args.output[0],
                              args.input_scale, source="stdin")
        dt, hold, source = (1.0 / args.rate if args.rate else None), args.hold, "stdin"
        offset_s = 0.5 if args.remove_offset == "initial" else None
    else:
        record = records[0]
        if band[1] >= math.pi / record.dt:
            raise BenchError(f"--band: upper end {band[1]} rad/s must be below the Nyquist "
                             f"frequency {math.pi / record.dt:.2f} rad/s of {args.data}")
        samples, dt, hold, source = record_samples(record), record.dt, record.hold, args.data
        offset_s = None
    every = args.every or 0.5
    if dt is not None and every < dt:
        raise BenchError(f"--every: {every} s is shorter than the sample interval {dt:.6g} s")
    json_out = None
    if args.json == "-":
        json_out = sys.stdout
    elif args.json:
        json_out = open(args.json, "w", encoding="utf-8")  # noqa: SIM115 (closed below)
    rule = stop_rule(args)
    updates = []
    try:
        _, loop, stopped = watch(
            samples, settings, hold, dt=dt, every_s=every, clock=clock_for(args.speed),
            flight_condition=flight_condition(args), rule=rule,
            draws=args.draws or LEVEL_DRAWS, emit=write_stream(updates, json_out),
            report=lambda line: print(f"loes-bench watch: {line}", file=sys.stderr),
            source=source, offset_s=offset_s)
    finally:
        if json_out not in (None, sys.stdout):
            json_out.close()
    out = sys.stderr if args.json == "-" else sys.stdout
    if loop is None:
        print("watch: no samples to identify", file=out)
    elif loop.enough_at is not None:
        print(f"watch: enough at t = {loop.enough_at.t_s:.2f} s: {loop.enough_at.reason}",
              file=out)
    else:
        last = updates[-1].reason if updates else "no update"
        print(f"watch: never enough; at the end: {last}", file=out)
    return 1 if stopped else 0
