"""One call from a flight-record file to identification records: read, units, grid, windows."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from bench.errors import DataError
from bench.record import MIN_SAMPLES, Record
from bench.records import formats, windows
from bench.records.channel import UNITS, unit_factor
from bench.records.conventions import accel_to_nz, station_correction
from bench.records.grid import MAX_STEP_RATIO, resample

__all__ = ["read_record", "read_channels"]


def read_channels(path, specs: dict[str, str], time: str | None = None):
    """The format of ``path`` and its channels ``specs`` (role -> name), each with its own
    time stamps (:class:`bench.records.channel.Channel`)."""
    path = Path(path)
    fmt = formats.detect(path)
    return fmt, formats.reader(fmt)(path, specs, time)


def _output_unit(ch, given: str | None, path: Path, word: str) -> tuple[float, dict]:
    unit = given if given is not None else ch.unit
    if unit is None:
        return 1.0, {"unit": None}
    where = (f"{path}: --output-unit" if given is not None
             else f"{path}: {word} {ch.name!r} units attribute")
    factor, target = unit_factor(unit, where, UNITS)
    info = {"unit": unit, "unit_source": "given" if given is not None else "file",
            "converted_to": target, "factor": factor}
    if given is not None and ch.unit is not None and ch.unit.strip() != given.strip():
        file_factor = UNITS.get(ch.unit.strip())
        if file_factor is None or file_factor != (factor, target):  # the same unit spelt twice
            raise DataError(f"{path}: --output-unit {given}: {word} {ch.name!r} states its unit "
                            f"as {ch.unit!r}; the file's unit is not overridden (drop "
                            "--output-unit, or fix the file's units attribute)")
        info["file_unit"] = ch.unit
    return factor, info


def _units_per_output(output_unit, n: int, path: Path) -> list:
    """``--output-unit`` as one unit (or None) per output: a string is the first output's."""
    if output_unit is None or isinstance(output_unit, str):
        return [output_unit] + [None] * (n - 1)
    units = list(output_unit)
    if len(units) > n:
        raise DataError(f"{path}: --output-unit: given {len(units)} times for {n} output(s); "
                        "give at most one per --output, in their order")
    return units + [None] * (n - len(units))


def _check(record_values: dict, path: Path, word: str, names: dict) -> None:
    """The rules every identification record meets (as :func:`bench.record.read_csv_record`)."""
    n = len(record_values["input"])
    if n < MIN_SAMPLES:
        raise DataError(f"{path}: {n} samples; at least {MIN_SAMPLES} are needed")
    for role in ("input", "output"):
        x = record_values[role]
        if np.ptp(x) == 0:
            raise DataError(f"{path}: {word} {names[role]!r}: the {role} is constant; "
                            "nothing to identify")
        scale = float(np.max(np.abs(x)))
        if not 1e-100 < scale < 1e100:
            raise DataError(f"{path}: {word} {names[role]!r}: peak magnitude {scale:.3g} is "
                            "outside 1e-100..1e100; rescale the units")


def _window(window, path: Path) -> tuple[float, float] | str | None:
    if window is None or window == "auto":
        return window
    try:
        t0, t1 = (float(v) for v in window)
    except (TypeError, ValueError):
        raise DataError(f"{path}: window {window!r}: give T0 T1 in seconds or 'auto'") from None
    if not (math.isfinite(t0) and math.isfinite(t1)):
        raise DataError(f"{path}: window [{t0}, {t1}] s: both ends must be finite")
    return t0, t1


def read_record(path, time: str | None = None, input: str | None = None,
                output: str | None = None, *, rate_hz: float | None = None, window=None,
                input_scale: float = 1.0, output_unit: str | list | None = None,
                hold: str = "none", channels: dict[str, str] | None = None,
                accel_axis: str = "nz", accel_station_m: float | None = None,
                max_step_ratio: float = MAX_STEP_RATIO) -> list[Record]:
    """Identification records from a flight-record file of any supported format.

    Parameters
    ----------
    path : str or Path
        A ``.csv``, ``.mat`` (v5 or v7.3), ``.h5``/``.hdf5`` or PX4 ``.ulg`` file; the format
        is recognised by content, then extension (:mod:`bench.records.formats`).
    time, input, output : str
        Channel names (:mod:`bench.records.channel`): a column, variable, dataset path or ULog
        ``topic.field[i]``. ``time`` is optional for ULog (each topic has its own). ``output``
        may be a list: several outputs (a LOES form's, ``bench.forms``), ``Record.outputs`` of
        shape ``(N, k)``.
    rate_hz : float, optional
        Rate of the uniform grid; default: the channels' own, or the lowest of input and output
        where they differ (:mod:`bench.records.grid`).
    window : (T0, T1), "auto" or None
        ``(T0, T1)``: seconds of the file's clock (ULog: from the log's start); ``"auto"``: every
        excited segment (:mod:`bench.records.windows`), one record each; None: the whole record.
    input_scale : float
        Factor applied to the input (e.g. -1 for a stick whose positive sense is nose down).
    output_unit : str, optional
        Unit of the output samples (``deg/s``, ``deg``, ``m/s^2`` ...; keys of
        :data:`bench.records.channel.UNITS`), converted to rad/s, rad or g; a list gives one per
        output (a string: the first output's); default the unit the file states, else none (the
        samples are used as they are). A unit that disagrees with the one the file states is an
        error, not an override.
    accel_axis : "nz" or "az"
        The convention of every accelerometer output (unit g) and of the ``nz`` channel
        (:mod:`bench.records.conventions`): ``nz`` positive up, or body ``az`` positive down
        (converted, ``nz = -az``).
    accel_station_m : float, optional
        The accelerometer's distance ahead of the centre of gravity (m): its outputs and the
        ``nz`` channel are corrected to the c.g. with the pitch acceleration of the rate output
        (:func:`bench.records.conventions.station_correction`); None: unknown, not corrected.
    hold : str
        ``Record.hold`` ("none": samples of continuous signals; "zoh": the input is held
        between its samples, and is put on the grid as held, :mod:`bench.records.grid`).
    channels : dict, optional
        Extra channels (name -> channel name, e.g. ``{"nz": ..., "alpha": ...}``), resampled
        onto the same grid into ``Record.channels``.

    Returns
    -------
    list of Record
        One per window; ``provenance`` says the format, each channel's name, rate, unit and
        treatment, the grid's rate and why, and the window (in the file's clock).

    Raises
    ------
    DataError
        One line naming the file and the field for any bad file, name or argument.
    """
    path = Path(path)
    if input is None or output is None:
        raise DataError(f"{path}: --input and --output are required")
    outputs = [output] if isinstance(output, str) else list(output)
    output = outputs[0]
    if input in outputs:
        raise DataError(f"{path}: --input and --output name the same column {input!r}")
    twice = next((o for i, o in enumerate(outputs) if o in outputs[:i]), None)
    if twice is not None:
        raise DataError(f"{path}: --output names the column {twice!r} twice")
    further = {f"output_{k}": name for k, name in enumerate(outputs[1:], start=2)}
    specs = {"input": input, "output": output, **further, **(channels or {})}
    fmt, chans = read_channels(path, specs, time)
    word = formats.field_word(fmt)
    output_roles = ["output", *further]
    unit_infos = {}
    for role, given in zip(output_roles, _units_per_output(output_unit, len(output_roles), path),
                           strict=True):
        factor, unit_infos[role] = _output_unit(chans[role], given, path, word)
        values = chans[role].values * factor
        if unit_infos[role].get("converted_to") == "g":  # an accelerometer: its declared axis
            values = accel_to_nz(values, accel_axis)
            unit_infos[role]["accel_axis"] = accel_axis
        chans[role] = replace(chans[role], values=values)
    if not (math.isfinite(input_scale) and input_scale != 0):
        raise DataError(f"{path}: --input-scale: must be a finite non-zero number, got "
                        f"{input_scale!r}")
    if accel_station_m is not None and not math.isfinite(accel_station_m):
        raise DataError(f"{path}: --accel-station: must be a finite distance in m, got "
                        f"{accel_station_m!r}")
    if "nz" in (channels or {}):
        chans["nz"] = replace(chans["nz"], values=accel_to_nz(chans["nz"].values, accel_axis))
    chans["input"] = replace(chans["input"], values=chans["input"].values * input_scale)
    rate_role = next((r for r in output_roles if unit_infos[r].get("converted_to") == "rad/s"),
                     None)
    accel_roles = [r for r in output_roles if unit_infos[r].get("converted_to") == "g"]
    if accel_station_m is not None and (rate_role is None or not (
            accel_roles or "nz" in (channels or {}))):
        raise DataError(f"{path}: --accel-station: corrects an accelerometer output (unit g) "
                        "with the pitch acceleration, so it needs a pitch-rate output in rad/s "
                        "or deg/s (--output-unit) and an acceleration output or --nz")
    window = _window(window, path)
    grid = resample(chans, path, word, rate_hz=rate_hz,
                    window=window if isinstance(window, tuple) else None,
                    max_step_ratio=max_step_ratio, held=("input",) if hold == "zoh" else ())
    if window == "auto":
        segments = windows.excited_segments(grid.time_s, grid.values["input"])
        if not segments:
            raise DataError(f"{path}: {word} {input!r}: the input is constant; nothing to "
                            "identify")
        rule = f"auto: {windows.AUTO_RULE}"
    else:
        segments = [(0, len(grid.time_s))]
        rule = "given" if window is not None else "whole record"
    chan_info = {
        role: {"name": ch.name, "time": ch.time_name, "samples": int(ch.values.size),
               "rate_hz": grid.channel_rates_hz[role], "treatment": grid.notes[role]}
        for role, ch in chans.items()}
    chan_info["input"]["scale"] = float(input_scale)
    for role in output_roles:
        chan_info[role].update(unit_infos[role])
    if "nz" in chan_info:
        chan_info["nz"]["accel_axis"] = accel_axis
    for role in [*accel_roles, *(["nz"] if "nz" in (channels or {}) else [])]:
        chan_info[role]["station_m"] = accel_station_m  # None: unknown, not corrected
    records = []
    for k, (i0, i1) in enumerate(segments, start=1):
        part = {role: v[i0:i1] for role, v in grid.values.items()}
        if accel_station_m is not None:
            for role in [*accel_roles, *(["nz"] if "nz" in (channels or {}) else [])]:
                part[role] = station_correction(part[role], part[rate_role],
                                                1.0 / grid.rate_hz, accel_station_m)
        _check(part, path, word, specs)
        for role in further:
            _check({"input": part["input"], "output": part[role]}, path, word,
                   {"input": input, "output": further[role]})
        t = grid.time_s[i0:i1]
        provenance = {
            "format": fmt, "file": str(path), "rate_hz": grid.rate_hz,
            "rate_rule": grid.rate_rule, "channels": chan_info,
            "window": {"rule": rule, "t0_s": float(t[0]), "t1_s": float(t[-1]),
                       "segment": k, "segments": len(segments)}}
        y = (np.column_stack([part["output"], *(part[r] for r in further)]) if further
             else part["output"])
        records.append(Record(time_s=t - t[0], inputs=part["input"], outputs=y,
                              hold=hold, source=str(path),
                              channels={r: part[r] for r in channels or {}},
                              provenance=provenance,
                              output_names=tuple(outputs) if further else ()))
    return records
