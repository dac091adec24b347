"""CSV records: a header row, one column per signal, a time column in seconds.

The file is parsed by :func:`bench.record.read_csv_columns` (its column rules and messages); a
``NAME@TIME`` channel takes its own time column.
"""

from __future__ import annotations

from pathlib import Path

from bench.errors import DataError
from bench.record import check_columns, csv_column, read_csv_columns
from bench.records.channel import Channel, ChannelName, parse_name

__all__ = ["read", "WORD"]

WORD = "column"


def read(path: Path, specs: dict[str, str], time: str | None) -> dict[str, Channel]:
    """The channels ``specs`` (role -> column name) of the CSV file ``path``."""
    cols = read_csv_columns(path)
    check_columns(cols, path, ({"--time": time} if time is not None else {})
                  | {f"--{role}": parse_name(text).base
                     for role, text in specs.items() if text not in cols})
    out = {}
    for role, text in specs.items():
        name = ChannelName(text, text) if text in cols else parse_name(text)
        if name.index is not None:
            raise DataError(f"{path}: --{role} {text!r}: no such column, and a CSV column has "
                            "no index; name the column as its header says")
        base, time_name = name.base, name.time or time
        if time_name is None:
            raise DataError(f"{path}: --time: required for a CSV file (the time column, s)")
        out[role] = Channel(name=text, time_s=csv_column(cols, path, time_name, "--time"),
                            # NaN outside the span used is no error (bench.records.grid)
                            values=csv_column(cols, path, base, f"--{role}", finite=False),
                            time_name=time_name)
    return out
