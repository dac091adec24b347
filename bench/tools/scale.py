"""Scale of a study (``python -m bench.tools.scale``): identifications per second on N local
worker processes, the store's write rate, and where the limit lies.

The study is one cheap case, the F-14 3-2-1-1 record (``scenarios/f14_3211.toml``) at 10 %
noise identified by czt-eem-oem, with ``--runs`` seeds, run by the harness as ``loes-bench run
--workers N`` runs it (process pool, chunks of 25 runs, every chunk written to the SQLite store
by the main process as it arrives). Measured in the same session:

- the study's wall time, hence identifications per second;
- the time the main process spent writing chunks to the store (the one serial step of a study)
  and the store's write rate during the study (rows per second of write time);
- the store's ceiling: the same rows written again, chunk by chunk, into a fresh store with
  nothing else running in this process;
- the workers' busy share: the runs' own measured identification time (``seconds``) over
  ``workers x wall``, and the CPUs this process may use;
- reading the runs back and the result document (what every report does first).

The limit is the first resource that saturates: the CPUs when the workers' busy share times
the workers reaches the CPUs available; the store when the write time approaches the wall time.
"""

from __future__ import annotations

import argparse
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

from bench import scenario
from bench.study import harness
from bench.study.results import result_document
from bench.study.store import RunResult, Store

__all__ = ["measure", "scale_scenario", "main"]

ROOT = Path(__file__).resolve().parents[2]
CHUNK_SIZE = 25  # the harness's default chunk


def scale_scenario() -> scenario.Scenario:
    """``scenarios/f14_3211.toml`` cut to its one case at 10 % noise, czt-eem-oem."""
    path = ROOT / "scenarios" / "f14_3211.toml"
    text = path.read_text().replace('"noise.level" = [0.0, 0.1, 0.2, 0.3]\n', "")
    text = text.replace('"identify.method" = ["czt-eem-oem", "fft-ls"]\n', "")
    return scenario.loads(text.replace("[matrix]\n", ""), path)


class _TimedStore:
    """The study's store with the main process's time in ``put_runs`` counted."""

    def __init__(self, store: Store):
        self._store, self.write_s, self.writes = store, 0.0, 0

    def put_runs(self, rows):
        t0 = time.perf_counter()
        self._store.put_runs(rows)
        self.write_s += time.perf_counter() - t0
        self.writes += 1

    def __getattr__(self, name):
        return getattr(self._store, name)


def _ceiling(rows: list[dict], n_rows: int, folder: Path) -> tuple[float, float]:
    """Rows per second (wall, and of this process's CPU time) the store takes, chunk by chunk,
    with nothing else to do: ``n_rows`` rows (the study's, repeated under new run indices),
    written into a fresh store."""
    with Store(folder / "ceiling.sqlite") as store:
        t0, c0 = time.perf_counter(), time.process_time()
        for i in range(0, n_rows, CHUNK_SIZE):
            store.put_runs([RunResult.from_row({**rows[k % len(rows)], "run_index": k})
                            for k in range(i, min(i + CHUNK_SIZE, n_rows))])
        return (n_rows / (time.perf_counter() - t0), n_rows / (time.process_time() - c0))


def _cpu_s(who) -> float:
    usage = resource.getrusage(who)
    return usage.ru_utime + usage.ru_stime


def measure(runs: int = 100_000, workers: int = 4, store_rows: int = 100_000) -> dict:
    """Run the scale study and return its figures (module docstring)."""
    sc = scale_scenario()
    tmp = Path(tempfile.mkdtemp(prefix="loes-scale-"))
    try:
        store = harness.open_store(sc, tmp / "study", resume=False, fresh=True)
        with store:
            timed = _TimedStore(store)
            main0, children0 = _cpu_s(resource.RUSAGE_SELF), _cpu_s(resource.RUSAGE_CHILDREN)
            wall = harness.run_study(sc, runs, timed, workers=workers, chunk_size=CHUNK_SIZE)
            main_cpu = _cpu_s(resource.RUSAGE_SELF) - main0
            workers_cpu = _cpu_s(resource.RUSAGE_CHILDREN) - children0  # the pool, joined
            t0 = time.perf_counter()
            rows = store.runs()
            read_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            result_document(store)
            document_s = time.perf_counter() - t0
        ceiling, ceiling_cpu = _ceiling(rows, store_rows, tmp)
        db_bytes = (tmp / "study" / "results.sqlite").stat().st_size
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    busy_s = sum(r["seconds"] for r in rows)
    cpus = harness.default_workers()
    return {
        "runs": len(rows), "workers": workers, "cpus": cpus, "chunk_size": CHUNK_SIZE,
        "wall_s": wall, "identifications_per_s": len(rows) / wall,
        "identify_ms_median_in_workers": 1e3 * sorted(r["seconds"] for r in rows)[len(rows) // 2],
        "run_wall_s_in_workers": busy_s,
        "workers_cpu_s": workers_cpu, "workers_cpu_ms_per_run": 1e3 * workers_cpu / len(rows),
        "cpus_used_by_workers": workers_cpu / wall,
        "main_cpu_s": main_cpu, "main_cpu_share_of_wall": main_cpu / wall,
        "ceiling_identifications_per_s_on_these_cpus": cpus * len(rows) / workers_cpu,
        "store_write_s": timed.write_s, "store_writes": timed.writes,
        "store_write_share_of_wall": timed.write_s / wall,
        "store_rows_per_write_s": len(rows) / timed.write_s,
        "store_ceiling_rows_per_s": ceiling, "store_ceiling_rows": store_rows,
        "store_ceiling_rows_per_cpu_s": ceiling_cpu,
        "store_bytes_per_run": db_bytes / len(rows),
        "read_runs_s": read_s, "result_document_s": document_s,
    }


def markdown(r: dict) -> str:
    """The figures as the Markdown section ``docs/cluster.md`` quotes."""
    return "\n".join([
        f"| figure ({r['runs']} runs, {r['workers']} worker processes, {r['cpus']} CPUs) "
        "| value |", "|---|---|",
        f"| wall time | {r['wall_s']:.1f} s |",
        f"| identifications per second | {r['identifications_per_s']:.0f} |",
        f"| median identification in a worker | {r['identify_ms_median_in_workers']:.2f} ms |",
        f"| workers' CPU time per run (getrusage) | {r['workers_cpu_ms_per_run']:.2f} ms |",
        f"| CPUs the workers got (their CPU time / wall) | {r['cpus_used_by_workers']:.2f} |",
        f"| main process CPU (store, scheduling) / wall | {r['main_cpu_share_of_wall']:.1%} |",
        f"| identifications per second the {r['cpus']} CPUs would give at that CPU time | "
        f"{r['ceiling_identifications_per_s_on_these_cpus']:.0f} |",
        f"| store: main process writing | {r['store_write_s']:.1f} s "
        f"({r['store_write_share_of_wall']:.1%} of wall, {r['store_writes']} chunks) |",
        f"| store: rows per second of write time, during the study | "
        f"{r['store_rows_per_write_s']:.0f} |",
        f"| store: ceiling, {r['store_ceiling_rows']} rows alone | "
        f"{r['store_ceiling_rows_per_s']:.0f} rows/s ({r['store_ceiling_rows_per_cpu_s']:.0f} "
        "per CPU second) |",
        f"| store: size per run | {r['store_bytes_per_run']:.0f} bytes |",
        f"| reading the runs back / the result document | {r['read_runs_s']:.1f} s / "
        f"{r['result_document_s']:.1f} s |", ""])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.tools.scale", description=__doc__
                                .split("\n\n")[0])
    p.add_argument("--runs", type=int, default=100_000, help="runs of the one case")
    p.add_argument("--workers", type=int, default=4, help="local worker processes")
    p.add_argument("--store-rows", type=int, default=100_000,
                   help="rows written for the store's ceiling")
    p.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = p.parse_args(argv)
    if min(args.runs, args.workers, args.store_rows) < 1:
        print("scale: --runs and --workers must be at least 1", file=sys.stderr)
        return 2
    res = measure(args.runs, args.workers, args.store_rows)
    sys.stdout.write(markdown(res))
    if args.json:
        from bench.jsonio import write_json

        write_json(args.json, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
