"""A measured record: uniformly sampled input and output, and how the input was held.

``hold = "zoh"``: the input samples were held constant between samples (a simulation stepping a
held stick value, an on-board signal generator); the identifier applies the hold's transfer
function ``(1 - exp(-s dt)) / (s dt)`` to the input transform. ``hold = "none"``: the samples are
samples of continuous signals (recorded flight data, SIDPAC's example data); both transforms
then treat the samples alike.

Reading CSV files lives here for every caller (flight records, the ``csv`` input kind):
:func:`read_csv_columns` and :func:`csv_column`.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from bench.checks import MIN_SAMPLES, did_you_mean
from bench.errors import DataError

__all__ = ["Record", "HOLDS", "read_csv_record", "read_csv_columns", "csv_column", "check_columns",
           "MIN_SAMPLES", "remove_offsets", "OFFSETS"]

OFFSETS = ("none", "initial")

HOLDS = ("zoh", "none")


@dataclass(frozen=True)
class Record:
    """Uniformly sampled ``inputs`` and ``outputs`` at ``time_s`` (seconds).

    ``outputs`` is 1-D (one output, as interface v1) or ``(N, k)``: ``k`` outputs in the order
    of ``output_names`` (a LOES form's outputs, ``bench.forms``).
    """

    time_s: np.ndarray
    inputs: np.ndarray
    outputs: np.ndarray
    hold: str = "zoh"
    source: str = ""
    channels: dict[str, np.ndarray] = field(default_factory=dict)
    # where the samples came from and what was done to them (bench.records.read_record)
    provenance: dict = field(default_factory=dict)
    output_names: tuple[str, ...] = ()

    @property
    def n_outputs(self) -> int:
        """How many outputs the record holds."""
        return 1 if np.ndim(self.outputs) == 1 else int(np.shape(self.outputs)[1])

    def output_columns(self) -> np.ndarray:
        """The outputs as rows, shape ``(k, N)``, one output or several alike."""
        y = np.asarray(self.outputs)
        return y.T if y.ndim > 1 else y[None, :]

    @property
    def dt(self) -> float:
        return float(self.time_s[1] - self.time_s[0])

    @property
    def duration_s(self) -> float:
        """The span of the samples, ``(N - 1) dt`` (the transforms' ``T``)."""
        return float((len(self.time_s) - 1) * self.dt)


def read_csv_columns(path, what: str = "file") -> dict[str, list[str]]:
    """The columns of the CSV file ``path`` by header name, as text (one value per data row).

    The first row names the columns; empty rows are skipped. Raises :class:`DataError`, one
    line naming the file, for a missing file (``no such {what}``), a folder, a file that is not
    UTF-8 text, an empty file, a header naming a column twice, and a row with more or fewer
    fields than the header.
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                raise DataError(f"{path}: the file is empty")
            header = [h.strip() for h in header]
            twice = next((h for i, h in enumerate(header) if h in header[:i]), None)
            if twice is not None:
                raise DataError(f"{path}: the header names column {twice!r} twice")
            cols = {h: [] for h in header}
            for line_no, row in enumerate(reader, start=2):
                if not row:
                    continue
                if len(row) != len(header):
                    raise DataError(f"{path}: line {line_no}: {len(row)} fields, header has "
                                    f"{len(header)}")
                for h, v in zip(header, row, strict=True):
                    cols[h].append(v)
    except FileNotFoundError:
        raise DataError(f"{path}: no such {what}") from None
    except UnicodeDecodeError:
        raise DataError(f"{path}: not a text CSV file") from None
    except IsADirectoryError:
        raise DataError(f"{path}: a folder, not a CSV file") from None
    return cols


def check_columns(cols: dict[str, list[str]], path, wanted: dict[str, str]) -> None:
    """Every column of ``wanted`` (option -> column name) that ``cols`` lacks, in one
    :class:`DataError` with the columns that exist (and the separator, where the header looks
    split by another one than the comma)."""
    missing = [(field, name) for field, name in wanted.items() if name not in cols]
    if not missing:
        return
    names = "; ".join(f"{field} {name!r}: no such column{did_you_mean(name, cols)}"
                      for field, name in missing)
    raise DataError(f"{path}: {names}; the columns are {', '.join(cols)}"
                    + _separator_hint(cols))


_SEPARATORS = {";": "semicolon", "\t": "tab", "|": "vertical bar"}


def _separator_hint(cols) -> str:
    header = list(cols)
    if len(header) != 1:
        return ""
    for sep, word in _SEPARATORS.items():
        if sep in header[0]:
            return (f" (one column only: the file looks {word}-separated; the bench reads "
                    "comma-separated CSV, so save it with commas)")
    return ""


def csv_column(cols: dict[str, list[str]], path, name: str, field: str,
               finite: bool = True) -> np.ndarray:
    """Column ``name`` of :func:`read_csv_columns`'s ``cols`` as finite floats.

    ``field`` says where the name came from (``"--output"``) in the error for a missing column;
    a value that is not a number, NaN or inf is an error naming the column and the data row
    (NaN and inf are let through with ``finite=False``: the caller checks the span it uses).
    """
    if name not in cols:
        hint = did_you_mean(name, cols) or f" (columns: {', '.join(cols)})"
        raise DataError(f"{path}: {field} {name!r}: no such column{hint}{_separator_hint(cols)}")
    try:
        x = np.array([float(v) for v in cols[name]])
    except ValueError as exc:
        raise DataError(f"{path}: column {name!r}: not a number ({exc})") from None
    if finite and not np.all(np.isfinite(x)):
        bad = int(np.flatnonzero(~np.isfinite(x))[0])
        raise DataError(f"{path}: column {name!r}: NaN or inf at data row {bad + 1}; "
                        "every sample must be finite")
    return x


def read_csv_record(path, time: str, input: str, output: str, hold: str = "none",
                    channels: dict[str, str] | None = None) -> Record:
    """Load a flight-test record from a CSV file with a header row.

    ``channels`` maps extra channel names to columns (``{"nz": "nz_g", "alpha": "aoa"}``); they
    land in ``Record.channels`` under their names, checked like the others.

    Raises :class:`DataError` (one line naming the file and the column) for a missing column,
    a value that is not a finite number, a non-uniform or non-increasing time column, fewer than
    :data:`MIN_SAMPLES` samples, or an input with no excitation (all samples equal).
    """
    path = Path(path)
    cols = read_csv_columns(path)
    check_columns(cols, path, {"--time": time, "--input": input, "--output": output,
                               **{f"--{k}": v for k, v in (channels or {}).items()}})
    t = csv_column(cols, path, time, "--time")
    u = csv_column(cols, path, input, "--input")
    y = csv_column(cols, path, output, "--output")
    if len(t) < MIN_SAMPLES:
        raise DataError(f"{path}: {len(t)} samples; at least {MIN_SAMPLES} are needed")
    steps = np.diff(t)
    dt = float(np.median(steps))
    if dt <= 0 or np.any(steps <= 0):
        raise DataError(f"{path}: column {time!r}: time must increase strictly")
    if np.max(np.abs(steps - dt)) > 1e-3 * dt:
        worst = int(np.argmax(np.abs(steps - dt)))
        raise DataError(f"{path}: column {time!r}: non-uniform sampling (step {steps[worst]:.6g} s "
                        f"at row {worst + 2}, median {dt:.6g} s); resample to a uniform grid first")
    if np.ptp(u) == 0:
        raise DataError(f"{path}: column {input!r}: the input is constant; nothing to identify")
    if np.ptp(y) == 0:
        raise DataError(f"{path}: column {output!r}: the output is constant; nothing to identify")
    if input == output:
        raise DataError(f"{path}: --input and --output name the same column {input!r}")
    for name, x in ((input, u), (output, y)):
        scale = float(np.max(np.abs(x)))
        if not 1e-100 < scale < 1e100:
            raise DataError(f"{path}: column {name!r}: peak magnitude {scale:.3g} is outside "
                            "1e-100..1e100; rescale the units")
    extra = {name: csv_column(cols, path, column, f"--{name}")
             for name, column in (channels or {}).items()}
    return Record(time_s=t - t[0], inputs=u, outputs=y, hold=hold, source=str(path),
                  channels=extra)


def remove_offsets(record: Record, mode: str = "none", initial_s: float = 0.5) -> Record:
    """The record as perturbations from trim.

    ``"initial"`` subtracts from input and output the mean of their first ``initial_s`` seconds
    (the trim the aircraft held before the manoeuvre); ``"none"`` keeps the samples as they are
    (a record already in perturbation form, or one whose model starts from rest, as SIDPAC's).
    """
    if mode == "none":
        return record
    n = max(1, int(round(initial_s / record.dt)))
    return replace(record, inputs=record.inputs - np.mean(record.inputs[:n]),
                   outputs=record.outputs - np.mean(record.outputs[:n], axis=0))
