"""Figures the reports write: one headless backend and one way of saving.

Every figure goes out as PNG; SVG besides on request (:func:`figure_formats`, ``run --svg``,
``report --svg``). PNG alone by a measured choice: the figures of a study are dense (a point per
run and case), and matplotlib's SVG writer takes several times the PNG's time on them
(``docs/speed.md``); the HTML report embeds the PNGs. The SVG is reproducible: no date in its
metadata and a fixed ``svg.hashsalt``, so the ids matplotlib gives clip paths and markers
(otherwise from a random salt) are the same on every run and a regenerated report differs only
where its numbers do.
"""

from __future__ import annotations

import contextlib
import contextvars
from pathlib import Path

__all__ = ["pyplot", "save_figure", "figure_formats", "render_parallel", "FORMATS",
           "DEFAULT_FORMATS"]

FORMATS = ("png", "svg")
DEFAULT_FORMATS = ("png",)
_FORMATS = contextvars.ContextVar("figure_formats", default=DEFAULT_FORMATS)


@contextlib.contextmanager
def figure_formats(formats):
    """Within the block every :func:`save_figure` writes ``formats`` (PNG first, always)."""
    unknown = set(formats) - set(FORMATS)
    if unknown:
        raise ValueError(f"figure formats must be among {FORMATS}, got {sorted(unknown)}")
    token = _FORMATS.set(tuple(f for f in FORMATS if f in formats or f == "png"))
    try:
        yield
    finally:
        _FORMATS.reset(token)


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, out_dir, name: str, tight: bool = False) -> list[Path]:
    """Write ``fig`` as ``out_dir/name.png`` (and ``.svg`` where :func:`figure_formats` asks
    for it), close it, return the paths."""
    import matplotlib

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    with matplotlib.rc_context({"svg.hashsalt": "loes-bench"}):
        for ext in _FORMATS.get():
            path = out_dir / f"{name}.{ext}"
            fig.savefig(path, dpi=110, bbox_inches="tight" if tight else None,
                        metadata={"Date": None} if ext == "svg" else None)
            paths.append(path)
    pyplot().close(fig)
    return paths


def render_parallel(jobs, workers: int | None = None) -> list:
    """``[fn(*args) for fn, args in jobs]``, each job in its own forked process where more than
    one CPU is at hand: matplotlib draws in one thread per process, and a report's figures do
    not depend on each other. Each child writes with the caller's :func:`figure_formats`.
    Results in the order of ``jobs``; Agg output does not depend on the process, so the files
    are the serial ones byte for byte."""
    import multiprocessing
    import os
    from concurrent.futures import ProcessPoolExecutor

    jobs = list(jobs)
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    workers = min(len(jobs), workers or cpus or 1)
    if workers <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        return [fn(*args) for fn, args in jobs]
    formats = _FORMATS.get()
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork")) as pool:
        futures = [pool.submit(_in_child, formats, fn, args) for fn, args in jobs]
        return [f.result() for f in futures]


def _in_child(formats, fn, args):
    with figure_formats(formats):
        return fn(*args)
