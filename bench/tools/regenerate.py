"""Regenerate every committed report under ``reports/`` at the current code, in one command.

Runs the documented regeneration commands one after the other (each study into
``reports/<scenario name>``, the input comparison, the tuning runs, the perf record) so that a
change that affects the numbers regenerates all of them, not a remembered subset::

    python -m bench.tools.regenerate                 # everything
    python -m bench.tools.regenerate table2 f16      # only these (names below)
    python -m bench.tools.regenerate --list

A step that fails stops the command with its exit code; the steps before it stay written.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
_CLI = [sys.executable, "-m", "bench"]


def _study(name: str, scenario: str) -> list[list[str]]:
    return [[*_CLI, "run", scenario, "--out", f"reports/{name}", "--fresh"]]


def _tune() -> list[list[str]]:
    steps = []
    for s in ("f14_3211", "f16_3211"):
        steps.append([*_CLI, "tune", f"scenarios/{s}.toml", "--vary",
                      "input.pulse_s=0.25:4.0:0.25", "--mc-seeds", "200", "--top", "8",
                      "--out", f"reports/tune/{s}", "--json", f"reports/tune/{s}/tune.json"])
    steps.append([*_CLI, "tune", "scenarios/f14_3211.toml", "--vary",
                  "input.pulse_s=0.5:3.0:0.25", "--objective",
                  "relative-std:zeta=1,omega=1,tau=0", "--equal-energy", "--noise-model",
                  "absolute", "--mc-seeds", "100", "--out", "reports/tune/f14_3211_classical"])
    return steps


def steps() -> dict[str, list[list[str]]]:
    """Every regeneration step by name, in the order they run."""
    out = {"table2": _study("table2", "scenarios/table2.toml")}
    for path in sorted((ROOT / "scenarios" / "studies").glob("*.toml")):
        if path.stem.startswith("inputs_"):
            continue  # the input comparison below runs these
        out[path.stem] = _study(path.stem, f"scenarios/studies/{path.name}")
    out["inputs"] = [[sys.executable, "-m", "bench.design.input_study",
                      "scenarios/studies/inputs_f14.toml", "scenarios/studies/inputs_f16.toml"]]
    out["tune"] = _tune()
    out["time_to_confidence"] = [[sys.executable, "-m", "bench.tools.time_to_confidence",
                                  "--seeds", "200", "--out", "reports/time_to_confidence.md"],
                                 [sys.executable, "-m", "bench.tools.time_to_confidence",
                                  "--seeds", "200", "--end-coverage", "--out",
                                  "reports/time_to_confidence_end.md"]]
    out["perf"] = [[*_CLI, "perf", "--out", "reports/perf.md"]]
    return out


def main(argv=None) -> int:
    all_steps = steps()
    parser = argparse.ArgumentParser(prog="python -m bench.tools.regenerate",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help=f"steps to run (default all): "
                        f"{', '.join(all_steps)}")
    parser.add_argument("--list", action="store_true", help="print the steps and exit")
    args = parser.parse_args(argv)
    unknown = [n for n in args.names if n not in all_steps]
    if unknown:
        print(f"regenerate: unknown step {unknown[0]!r}; the steps are "
              f"{', '.join(all_steps)}", file=sys.stderr)
        return 2
    chosen = args.names or list(all_steps)
    if args.list:
        for name in chosen:
            for cmd in all_steps[name]:
                print(f"{name}: {' '.join(cmd[1:])}")
        return 0
    for name in chosen:
        if name == "tune":
            shutil.rmtree(ROOT / "reports" / "tune", ignore_errors=True)
        for cmd in all_steps[name]:
            t0 = time.perf_counter()
            print(f"+ [{name}] {' '.join(cmd[1:])}", file=sys.stderr, flush=True)
            rc = subprocess.run(cmd, cwd=ROOT).returncode
            print(f"  [{name}] exit {rc} in {time.perf_counter() - t0:.0f} s", file=sys.stderr,
                  flush=True)
            if rc != 0:
                return rc
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
