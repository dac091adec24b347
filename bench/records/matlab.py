"""MATLAB ``.mat`` records: v4/v5/v7 through ``scipy.io.loadmat``; v7.3 is HDF5 inside
(:mod:`bench.records.hdf5`).

A channel is a variable (``q``), a field of a struct (``flight.q`` or ``flight/q``), and ``[i]``
picks column ``i`` (0-based) of a matrix whose rows are samples (``z[1]`` is MATLAB's
``z(:, 2)``). Time in seconds.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np

from bench.errors import DataError
from bench.records import hdf5
from bench.records.channel import Channel, ChannelName, column_of, did_you_mean, parse_name

__all__ = ["read", "is_v73", "WORD"]

WORD = hdf5.MATLAB_WORD


def is_v73(head: bytes) -> bool:
    """True for the first bytes of a MATLAB v7.3 file: HDF5 after its 512-byte header."""
    return head[512:520] == hdf5.SIGNATURE or head.startswith(hdf5.SIGNATURE)


def _names(tree: dict, prefix: str = "") -> list[str]:
    out = []
    for key, value in tree.items():
        if key.startswith("__"):
            continue
        out += _names(value, f"{prefix}{key}.") if isinstance(value, dict) else [prefix + key]
    return out


def _variable(tree: dict, path: Path, role: str, text: str, base: str):
    node = tree
    for part in base.replace("/", ".").split("."):
        if not isinstance(node, dict) or part not in node:
            raise DataError(f"{path}: --{role} {text!r}: no such {WORD}"
                            + did_you_mean(base, _names(tree), WORD + "s"))
        node = node[part]
    if isinstance(node, dict):
        raise DataError(f"{path}: --{role} {text!r}: a struct, not a numeric {WORD}"
                        + did_you_mean(base + ".", _names(tree), WORD + "s"))
    if not (isinstance(node, np.ndarray) and node.dtype.kind in "iufb"):
        raise DataError(f"{path}: --{role} {text!r}: not a numeric array")
    return node


def _find(tree: dict, text: str) -> bool:
    node = tree
    for part in text.replace("/", ".").split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def read(path: Path, specs: dict[str, str], time: str | None) -> dict[str, Channel]:
    """The channels ``specs`` (role -> variable name) of the MATLAB file ``path``."""
    with path.open("rb") as fh:
        if is_v73(fh.read(520)):
            return hdf5.read(path, specs, time, matlab=True)
    import scipy.io
    from scipy.io.matlab import MatReadError

    try:
        tree = scipy.io.loadmat(path, simplify_cells=True, squeeze_me=False)
    # scipy.io reports a truncated or corrupt file by whatever its parser hit first
    except (MatReadError, ValueError, TypeError, OSError, NotImplementedError, IndexError,
            KeyError, EOFError, struct.error, zlib.error, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: not a readable MATLAB file ({type(exc).__name__}: "
                        f"{exc or 'corrupt or truncated'})") from None
    out = {}
    for role, text in specs.items():
        name = ChannelName(text, text) if _find(tree, text) else parse_name(text)
        time_name = name.time or time
        if time_name is None:
            raise DataError(f"{path}: --time: required (the time {WORD}, s)")
        values = column_of(_variable(tree, path, role, text, name.base), name.index,
                           f"{path}: --{role} {text!r}")
        t_name = parse_name(time_name) if not _find(tree, time_name) else ChannelName(
            time_name, time_name)
        t = column_of(_variable(tree, path, "time", time_name, t_name.base), t_name.index,
                      f"{path}: --time {time_name!r}")
        out[role] = Channel(name=text, time_s=t, values=values, time_name=time_name)
    return out
