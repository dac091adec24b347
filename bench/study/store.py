"""The result store: one SQLite database (WAL) per study, written run by run as results arrive.

Tables: ``meta`` (schema version, scenario name and digest, provenance), ``cases`` (params,
truth) and ``runs`` (one :class:`RunResult` per case x seed, primary key ``(case_index,
run_index)``, so a resumed study can neither repeat nor duplicate a run). Reports and exports read
only this store.

Schema 2 (this one) adds the bench's acceptance (``bench.score.acceptance``) to each run:
``accepted``, ``refusal``, ``refusal_detail``, the identifier's own ``identifier_converged``, the
run's ``failure`` (``"simulation"``, ``"identifier_failed"``, ``"bug"`` or none) and a bug's
``traceback``; a store of schema 1 is refused with a message naming it.
"""

from __future__ import annotations

import json
import math
import sqlite3
from contextlib import closing
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from bench.errors import BenchError

__all__ = ["Store", "STORE_NAME", "SCHEMA_VERSION", "RunResult", "SIMULATION"]

STORE_NAME = "results.sqlite"
SCHEMA_VERSION = 2
SIMULATION = "simulation"
"""``RunResult.failure`` of a run whose plant could not be simulated."""

_DDL = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS cases (
    case_index INTEGER PRIMARY KEY, label TEXT NOT NULL, params TEXT NOT NULL,
    record_key TEXT NOT NULL, truth TEXT NOT NULL, info TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    case_index INTEGER NOT NULL, run_index INTEGER NOT NULL, method TEXT NOT NULL,
    accepted INTEGER NOT NULL, refusal TEXT, refusal_detail TEXT NOT NULL,
    identifier_converged INTEGER NOT NULL, failure TEXT, reason TEXT NOT NULL,
    estimate TEXT NOT NULL, std_error TEXT NOT NULL, cost REAL, iterations INTEGER,
    seconds REAL NOT NULL, extra TEXT NOT NULL, traceback TEXT,
    PRIMARY KEY (case_index, run_index));
CREATE TABLE IF NOT EXISTS arrays (name TEXT PRIMARY KEY, value TEXT NOT NULL);
"""


class StoreError(BenchError, ValueError):
    """The store at a path belongs to another study or is not a store."""


_JSON_FIELDS = ("estimate", "std_error", "extra")


@dataclass
class RunResult:
    """One Monte Carlo run as stored: the identifier's estimate, how its fit ended, and the
    bench's decision on it (``bench.score.acceptance``).

    Attributes
    ----------
    case_index, run_index : int
        The run's case and seed index.
    method : str
        The identifier.
    accepted : bool
        The estimate counts (statistics, levels, reports); the row's ``converged`` is this,
        its meaning in ``run --json`` (runs whose estimates count).
    refusal, refusal_detail : str or None, str
        The acceptance category when not accepted (``bench.score.acceptance.CATEGORIES``) and
        one line with the values; None and "" for a simulation failure, which has no
        estimate to judge.
    identifier_converged : bool
        The identifier's own termination flag (``Estimate.converged``).
    failure : str or None
        ``"simulation"``, ``"identifier_failed"`` or ``"bug"`` for a run that produced no
        estimate the rule could judge; None otherwise (a refused estimate is not a failure).
    reason : str
        The identifier's own termination reason, or what failed.
    estimate, std_error, extra : dict
        As ``identify --json`` (refused runs keep theirs).
    cost, iterations, seconds : float or None, int, float
    traceback : str or None
        The traceback of a ``bug``.
    """

    case_index: int
    run_index: int
    method: str
    accepted: bool = False
    refusal: str | None = None
    refusal_detail: str = ""
    identifier_converged: bool = False
    failure: str | None = None
    reason: str = ""
    estimate: dict = field(default_factory=dict)
    std_error: dict = field(default_factory=dict)
    cost: float | None = None
    iterations: int = 0
    seconds: float = 0.0
    extra: dict = field(default_factory=dict)
    traceback: str | None = None

    def __post_init__(self):
        self.accepted = bool(self.accepted)
        self.identifier_converged = bool(self.identifier_converged)
        self.iterations = int(self.iterations)
        if self.cost is not None:
            self.cost = float(self.cost) if math.isfinite(self.cost) else None

    def to_row(self) -> dict:
        """The row dict readers use (``converged`` is ``accepted``)."""
        return {**asdict(self), "converged": self.accepted}

    @classmethod
    def from_row(cls, row: dict) -> RunResult:
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in row.items() if k in names})

    def _values(self) -> tuple:
        return tuple(json.dumps(getattr(self, f.name)) if f.name in _JSON_FIELDS
                     else getattr(self, f.name) for f in fields(self))


_COLUMNS = tuple(f.name for f in fields(RunResult))


class Store:
    """A study's SQLite store at ``out_dir / results.sqlite``."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._con = sqlite3.connect(self.path, timeout=30.0)
        try:
            self._con.execute("PRAGMA journal_mode=WAL")
            self._con.execute("PRAGMA synchronous=NORMAL")
            self._con.executescript(_DDL)
        except sqlite3.DatabaseError as exc:
            self._con.close()
            raise StoreError(f"{self.path}: not a loes-bench result store ({exc})") from None

    @classmethod
    def open_existing(cls, path: Path) -> Store:
        path = Path(path)
        if path.is_dir():
            path = path / STORE_NAME
        if not path.exists():
            raise StoreError(f"{path}: no result store (run a study with --out first)")
        store = cls(path)
        version = store.meta().get("schema_version")
        if version != SCHEMA_VERSION:
            store.close()
            raise StoreError(f"{path}: schema_version: a store of schema {version}, this bench "
                             f"reads {SCHEMA_VERSION}; rerun the study with --fresh")
        return store

    def close(self):
        self._con.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # meta
    def meta(self) -> dict:
        with closing(self._con.execute("SELECT key, value FROM meta")) as cur:
            return {k: json.loads(v) for k, v in cur}

    def set_meta(self, values: dict):
        with self._con:
            self._con.executemany("INSERT OR REPLACE INTO meta VALUES (?, ?)",
                                  [(k, json.dumps(v)) for k, v in values.items()])

    # cases
    def put_case(self, case_index, label, params, record_key, truth, info):
        with self._con:
            self._con.execute("INSERT OR REPLACE INTO cases VALUES (?, ?, ?, ?, ?, ?)",
                              (case_index, label, json.dumps(params), record_key,
                               json.dumps(truth), json.dumps(info)))

    def cases(self) -> list[dict]:
        with closing(self._con.execute("SELECT * FROM cases ORDER BY case_index")) as cur:
            return [{"case_index": r[0], "label": r[1], "params": json.loads(r[2]),
                     "record_key": r[3], "truth": json.loads(r[4]), "info": json.loads(r[5])}
                    for r in cur]

    # arrays (clean records, frequency responses) for plots
    def put_arrays(self, name: str, arrays: dict):
        payload = {k: [float(x) for x in v] for k, v in arrays.items()}
        with self._con:
            self._con.execute("INSERT OR REPLACE INTO arrays VALUES (?, ?)",
                              (name, json.dumps(payload)))

    def arrays(self, name: str) -> dict | None:
        with closing(self._con.execute("SELECT value FROM arrays WHERE name = ?",
                                       (name,))) as cur:
            row = cur.fetchone()
        return None if row is None else {k: np.asarray(v) for k, v in json.loads(row[0]).items()}

    # runs
    def done(self) -> set[tuple[int, int]]:
        with closing(self._con.execute("SELECT case_index, run_index FROM runs")) as cur:
            return {(a, b) for a, b in cur}

    def put_runs(self, runs: list[RunResult]):
        """Write finished runs in one transaction (a run already stored is kept as it is)."""
        with self._con:
            self._con.executemany(
                f"INSERT OR IGNORE INTO runs ({', '.join(_COLUMNS)}) VALUES "
                f"({', '.join('?' * len(_COLUMNS))})", [r._values() for r in runs])

    def run_results(self, case_index: int | None = None) -> list[RunResult]:
        """The stored runs as :class:`RunResult`, in case and run order."""
        sql = f"SELECT {', '.join(_COLUMNS)} FROM runs"
        args: tuple = ()
        if case_index is not None:
            sql += " WHERE case_index = ?"
            args = (case_index,)
        sql += " ORDER BY case_index, run_index"
        with closing(self._con.execute(sql, args)) as cur:
            return [RunResult(**{c: json.loads(v) if c in _JSON_FIELDS else v
                                 for c, v in zip(_COLUMNS, r, strict=True)}) for r in cur]

    def runs(self, case_index: int | None = None) -> list[dict]:
        """The stored runs as row dicts (:meth:`RunResult.to_row`: ``converged`` is
        ``accepted``), in case and run order."""
        return [r.to_row() for r in self.run_results(case_index)]
