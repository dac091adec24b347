"""What a run needs from the process it runs in, wherever that is (the study's own process, a
pool worker, a Dask worker on another machine): one BLAS thread, the scenario's files, and the
versions of the packages that decide the numbers.

- Threads. Identifications are small linear algebra and studies parallelise over processes, so
  BLAS threads only oversubscribe the cores. The command line sets ``OPENBLAS_NUM_THREADS`` and
  friends before numpy loads, but a Dask worker, a notebook or a script has numpy loaded with
  its default pool already; :func:`one_blas_thread` limits it inside each task (threadpoolctl,
  which changes the running libraries' thread counts, not the environment).
- Files. A worker builds a plant from the case's table (``bench.study.prepare.plant_for``) and
  reads the files it names, at the absolute paths the scenario resolved at load
  (``bench.scenario.Scenario.files``); :func:`unreadable` is what every Dask worker checks
  before the first run, so a missing file is one line naming the worker and the file, not a
  study whose runs fail one by one.
- Versions. :func:`numeric_versions` of the client and of every worker must agree: runs of one
  study are bit for bit a serial run's only with the same numpy, scipy, JSBSim, FMPy and bench
  code.
"""

from __future__ import annotations

import functools
import hashlib
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path

__all__ = ["NUMERIC_PACKAGES", "one_blas_thread", "blas_threads", "numeric_versions",
           "unreadable", "version_mismatch"]

NUMERIC_PACKAGES = ("loes-bench", "numpy", "scipy", "jsbsim", "fmpy")
"""The packages whose versions decide a run's numbers (compared between client and workers)."""


@contextmanager
def one_blas_thread():
    """Run the block with one thread in every loaded BLAS / OpenMP pool (restored after)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        yield


def blas_threads() -> int:
    """The largest thread count of the BLAS / OpenMP pools loaded in this process (1 if none)."""
    from threadpoolctl import threadpool_info

    return max((int(p["num_threads"]) for p in threadpool_info()), default=1)


@functools.lru_cache(maxsize=1)
def numeric_versions() -> dict[str, str | None]:
    """Versions of :data:`NUMERIC_PACKAGES` in this process (None where not installed), and
    ``loes-bench source``: a digest of the bench's own Python files, since two checkouts of
    one version may differ."""
    out = {}
    for name in NUMERIC_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    package = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        digest.update(str(path.relative_to(package)).encode() + b"\0" + path.read_bytes())
    out["loes-bench source"] = digest.hexdigest()[:16]
    return out


def version_mismatch(client: dict, worker: dict) -> str | None:
    """The first package whose version differs between ``client`` and ``worker``
    (:func:`numeric_versions` of each), as ``"numpy 2.4.6 here, 2.3.0 there"``; None if none."""
    for name in (*NUMERIC_PACKAGES, "loes-bench source"):
        if client.get(name) != worker.get(name):
            return f"{name} {client.get(name)} here, {worker.get(name)} there"
    return None


def unreadable(paths) -> str | None:
    """The first of ``paths`` (files or folders) this process cannot read, with why; None if
    every one is readable."""
    for name in paths:
        path = Path(name)
        try:
            if path.is_dir():
                next(path.iterdir(), None)
            else:
                with path.open("rb") as stream:
                    stream.read(1)
        except OSError as exc:
            return f"{path} ({exc.strerror or exc})"
    return None
