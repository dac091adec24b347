"""Time-to-confidence study: ``python -m bench.tools.time_to_confidence [--seeds N] [--out F]``.

For each scenario below and each noise level, the czt-eem-oem case of the scenario watched
sample by sample (:func:`bench.stream.confidence.time_to_confidence`): the seconds of
manoeuvre until the stop rule fires (default targets of the plant's category, no Level
probability, stable over 4 updates of 0.5 s), how many runs never fire, and the coverage of
the noise-free estimate of the same record length by each 95 % interval at the moment it
fires. Seeds are the scenario's (``seed``, :func:`bench.noise.run_rng`). Run it with
``OPENBLAS_NUM_THREADS=1`` (as ``loes-bench`` sets for itself): the fits are small linear algebra.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from bench import scenario
from bench.stream.confidence import COVERED, coverage_at_end, time_to_confidence
from bench.stream.stop import StopRule, default_targets
from bench.study.prepare import prepare

__all__ = ["SCENARIOS", "NOISE_LEVELS", "run", "markdown", "main"]

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ("f14_3211.toml", "f14_sweep.toml", "f16_3211.toml", "f16_sweep.toml")
NOISE_LEVELS = (0.1, 0.2)


def run(seeds: int, scenarios=SCENARIOS, levels=NOISE_LEVELS, progress=None,
        end_coverage=False) -> list[dict]:
    """One row per scenario and noise level (module docstring); ``end_coverage``: the same runs'
    coverage on the whole record instead (:func:`bench.stream.confidence.coverage_at_end`)."""
    rows = []
    for name in scenarios:
        sc = scenario.load(ROOT / "scenarios" / name)
        for level in levels:
            case = next(c for c in sc.cases if c.params.get("noise.level") == level
                        and c.identify["method"] == "czt-eem-oem")
            prep = prepare(case, sc.base_dir)
            settings = dataclasses.replace(case.settings, end_terms="auto")
            category = prep.plant.flight_condition.category or "A"
            targets = default_targets(category)
            t0 = time.perf_counter()
            if end_coverage:
                res = coverage_at_end(prep, settings, seeds, sc.seed)
                rows.append({"scenario": name, "input": case.input["kind"], "noise_level": level,
                             "wall_s": time.perf_counter() - t0, **res})
                if progress:
                    progress(rows[-1])
                continue
            res = time_to_confidence(prep, settings, seeds, sc.seed,
                                     rule_factory=lambda t=targets: StopRule(t))
            rows.append({"scenario": name, "input": case.input["kind"], "category": category,
                         "wall_s": time.perf_counter() - t0, **res})
            if progress:
                progress(rows[-1])
    return rows


def end_markdown(rows: list[dict], seeds: int) -> str:
    """The whole-record coverage table (``--end-coverage``)."""
    lines = [f"Whole record, `--end-coverage --seeds {seeds}`: the same runs identified once on "
             "the whole record; the share whose 95 % interval covers the noise-free estimate "
             "of the whole record.", "",
             "| scenario | input | noise | runs | " + " | ".join(f"covers {q}" for q in COVERED)
             + " |", "|---" * (4 + len(COVERED)) + "|"]
    for r in rows:
        lines.append(f"| {r['scenario']} | {r['input']} | {r['noise_level']:.0%} | {r['runs']} | "
                     + " | ".join(f"{r['coverage'][q]:.0%}" for q in COVERED) + " |")
    return "\n".join(lines) + "\n"


def markdown(rows: list[dict], seeds: int) -> str:
    """The report."""
    lines = ["# Time to confidence: when the stop rule fires, and is it honest", "",
             f"`python -m bench.tools.time_to_confidence --seeds {seeds}`: czt-eem-oem watched "
             "sample by sample (updates every 0.5 s, end terms auto); stop rule: the default "
             "standard-error targets of the plant's category (bench.stream.stop.default_targets)"
             " for zeta, omega and tau, stable over 4 updates, no Level probability. Coverage: "
             "the share of fired runs whose 95 % interval of the quantity covers the noise-free "
             "estimate of the same record length (target >= 90 %).", "",
             "| scenario | input | noise | runs | fired | never | median s | p90 s | "
             + " | ".join(f"covers {q}" for q in COVERED) + " |",
             "|---" * (8 + len(COVERED)) + "|"]
    for r in rows:
        cov = [("-" if r["coverage"][q] is None else f"{r['coverage'][q]:.0%}")
               for q in COVERED]
        med = "-" if r["median_s"] is None else f"{r['median_s']:.1f}"
        p90 = "-" if r["p90_s"] is None else f"{r['p90_s']:.1f}"
        lines.append(f"| {r['scenario']} | {r['input']} | {r['noise_level']:.0%} | {r['runs']} "
                     f"| {r['fired']} | {r['never']} | {med} | {p90} | {' | '.join(cov)} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.tools.time_to_confidence")
    p.add_argument("--seeds", type=int, default=200)
    p.add_argument("--out", default="reports/time_to_confidence.md")
    p.add_argument("--scenario", action="append", help="of scenarios/ (default: the four)")
    p.add_argument("--end-coverage", action="store_true",
                   help="the runs' coverage on the whole record instead (a diagnostic)")
    args = p.parse_args(argv)
    if args.seeds < 1:
        print(f"time_to_confidence: --seeds: must be at least 1, got {args.seeds}",
              file=sys.stderr)
        return 2
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    done = []

    def progress(row):  # the report so far after every row: a long study keeps what it has
        done.append(row)
        out.write_text((end_markdown if args.end_coverage else markdown)(done, args.seeds))
        print(f"{row['scenario']} {row['noise_level']:.0%}: {row['wall_s']:.0f} s",
              file=sys.stderr)

    run(args.seeds, tuple(args.scenario or SCENARIOS), progress=progress,
        end_coverage=args.end_coverage)
    return 0


if __name__ == "__main__":
    sys.exit(main())
