"""Input comparison: which excitation a test engineer should fly, and by how much it wins.

The study is an ordinary scenario (``scenarios/studies/inputs_f14.toml``): one
``[[matrix.excitation]]`` group per input kind, all on the same record (equal duration) and
scaled to the same input RMS over the record (equal input energy, checked by
:func:`input_energy_problems`), crossed with the output-noise levels. It runs through the normal
harness (``loes-bench run``); :func:`write_report` turns its result document into
``inputs.md``: per noise level the relative RMSE of zeta, omega and tau of every input, the
winner and its margin.

Noise condition of the Monte Carlo study is the bench's (``bench.noise``): std = level x RMS of
each record's own clean output, so on a linear plant the input's size cancels and the inputs are
compared at equal output signal-to-noise ratio. A supplementary table
(:func:`absolute_noise_table`) predicts (``bench.design.tune``) the same comparison with the sensor
noise fixed in absolute terms (the noise std of the 3-2-1-1's record), where equal input energy
does matter.

Run it all with ``python -m bench.design.input_study SCENARIO... [--out DIR] [--seeds N]``:
each study into ``DIR/<name>/`` (the harness's store, results.json and report), and
``DIR/inputs.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np

from bench import scenario as scenario_mod
from bench.design import tune as design
from bench.errors import ScenarioError
from bench.inputs import make_input, relative_peak_factor
from bench.jsonio import write_json
from bench.report.labels import QUANTITIES
from bench.study import harness
from bench.study.prepare import time_grid
from bench.study.results import result_document

__all__ = ["input_energy_problems", "input_table", "error_table", "absolute_noise_table",
           "write_report", "run_study", "run", "main", "REFERENCE_LABEL"]

REFERENCE_LABEL = "3211"     # the input the others are compared with (the seed paper's)
_KEYS = design.ERROR_KEYS
_HEAD = " | ".join(QUANTITIES[k].short for k in _KEYS)  # zeta | omega | tau


def _groups(sc) -> dict:
    """One representative case per excitation label (the first noise level)."""
    out = {}
    for case in sc.cases:
        out.setdefault(case.params.get("excitation", case.input["kind"]), case)
    return out


def input_table(sc) -> list[dict]:
    """Per input: kind, when it ends, peak, RMS over the record and relative peak factor."""
    rows = []
    for label, case in _groups(sc).items():
        t = time_grid(case.record)
        u = make_input(case.input["kind"], t, base_dir=sc.base_dir, **case.input_params)
        on = np.flatnonzero(u)
        rows.append({"label": label, "kind": case.input["kind"],
                     "end_s": scenario_mod._input_end_s(case.input),
                     "duration_s": float(case.record["duration_s"]),
                     "amplitude": float(case.input["amplitude"]),
                     "peak": float(np.max(np.abs(u))), "rms": float(np.sqrt(np.mean(u * u))),
                     "relative_peak_factor": relative_peak_factor(u[on[0]:on[-1] + 1])})
    return rows


def input_energy_problems(sc, rtol: float = 1e-3) -> list[str]:
    """Where the study's inputs differ in record duration or input RMS (empty if equal)."""
    rows = input_table(sc)
    ref = rows[0]
    problems = []
    for r in rows[1:]:
        if r["duration_s"] != ref["duration_s"]:
            problems.append(f"{sc.path}: {r['label']}: record.duration_s {r['duration_s']:g} "
                            f"differs from {ref['label']}'s {ref['duration_s']:g}")
        if abs(r["rms"] - ref["rms"]) > rtol * ref["rms"]:
            problems.append(f"{sc.path}: {r['label']}: input RMS {r['rms']:.5f} differs from "
                            f"{ref['label']}'s {ref['rms']:.5f}; amplitude for equal energy: "
                            f"{r['amplitude'] * ref['rms'] / r['rms']:.6g}")
    return problems


def _rel(stat, key, truth) -> float:
    value = stat.get("rmse")
    return value / design._scale(key, truth) if value is not None else math.nan


def _robust(stat, key, truth) -> float:
    """Outlier-proof error: sqrt((median - truth)^2 + (IQR / 1.349)^2), relative."""
    if stat.get("median") is None:
        return math.nan
    spread = stat["iqr"] / 1.349
    return math.hypot(stat["median"] - truth[key], spread) / design._scale(key, truth)


def error_table(doc) -> dict:
    """``{noise level: {input label: {zeta, omega_rad_s, tau_s, mean}}}``: relative RMSE."""
    table: dict = {}
    for case in doc["cases"]:
        level = case["params"].get("noise.level")
        label = case["params"].get("excitation")
        row = {k: _rel(case["stats"][k], k, case["truth"]) for k in _KEYS}
        row["mean"] = float(np.mean([row[k] for k in _KEYS]))
        row["robust"] = float(np.mean([_robust(case["stats"][k], k, case["truth"])
                                       for k in _KEYS]))
        row["converged"] = f"{case['converged']}/{case['runs']}"
        table.setdefault(level, {})[label] = row
    return table


def absolute_noise_table(sc, level: float) -> dict:
    """Predicted relative error per input with the sensor noise fixed at ``level`` x RMS of the
    reference input's clean output (equal input energy, equal absolute noise)."""
    groups = _groups(sc)
    cases = {label: dataclasses.replace(c, noise={**c.noise, "level": 1.0})
             for label, c in groups.items()}
    preds = {label: design.predict(c, sc.base_dir) for label, c in cases.items()}
    sigma = level * preds[REFERENCE_LABEL].output_rms
    out = {}
    for label, pred in preds.items():
        scale = sigma / pred.output_rms
        errors = {k: math.hypot(pred.bias[k], pred.std[k] * scale) for k in _KEYS}
        row = {k: errors[k] / design._scale(k, pred.truth) for k in _KEYS}
        row["mean"] = float(np.mean([row[k] for k in _KEYS]))
        out[label] = row
    return out


def _frac(x) -> str:
    return "-" if x is None else f"{x:.3f}"


def _pct(x) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{100 * x:.1f}"


def _winner_lines(table: dict) -> tuple[list[str], dict]:
    lines, wins = [], {}
    for level, rows in sorted(table.items()):
        ranked = sorted(rows, key=lambda k: rows[k]["mean"])
        best, second = ranked[0], ranked[1]
        ref = rows.get(REFERENCE_LABEL, {}).get("mean", math.nan)
        wins[level] = best
        lines.append(f"| {level:.2f} | {best} | {_pct(rows[best]['mean'])} | {second} "
                     f"({_pct(rows[second]['mean'])}) | "
                     f"{rows[second]['mean'] / rows[best]['mean']:.2f}x | "
                     f"{ref / rows[best]['mean']:.2f}x |")
    return lines, wins


def _overall(table: dict, column: str = "mean") -> tuple[str, dict]:
    noisy = [lv for lv in table if lv and lv > 0] or list(table)
    labels = list(next(iter(table.values())))
    score = {lb: float(np.mean([table[lv][lb][column] for lv in noisy])) for lb in labels}
    return min(score, key=score.get), score


def _headline(score: dict, seeds) -> str:
    ranked = sorted(score, key=score.get)
    best, second = ranked[0], ranked[1]
    other = next((k for k in ranked[1:] if k.split(" (")[0] != best.split(" (")[0]), second)
    ref = score.get(REFERENCE_LABEL, math.nan)
    tie = 1.0 / math.sqrt(2 * seeds) if seeds else math.nan
    text = (f"**Fly the {best}.** Averaged over the noise levels above 0, its mean relative "
            f"RMSE of zeta, omega and tau is {_pct(score[best])} % against "
            f"{_pct(score[second])} % for the runner-up ({second}, "
            f"{score[second] / score[best]:.2f}x)")
    if other != second:
        text += f", {_pct(score[other])} % for the best other kind ({other}, " \
                f"{score[other] / score[best]:.2f}x)"
    if best != REFERENCE_LABEL:
        text += f" and {_pct(ref)} % for the seed paper's 3-2-1-1 ({ref / score[best]:.2f}x)"
    text += "."
    if score[second] / score[best] - 1 < 2 * tie:
        text += (f" The {best} and the {second} are tied within the Monte Carlo uncertainty "
                 f"(an RMSE of {seeds} runs is known to about {100 * tie:.0f} %).")
    return text


def _section(doc: dict, sc) -> tuple[list[str], dict]:
    """The report section of one study and its summary (for ``inputs.json``)."""
    table = error_table(doc)
    inputs = input_table(sc)
    limits = {c["params"].get("excitation"): design.limit_fraction(c.get("plant_info") or {})
              for c in doc["cases"]}
    best, score = _overall(table)
    robust_best, robust = _overall(table, "robust")
    case0, truth0 = sc.cases[0], doc["cases"][0]["truth"]
    abs_level = 0.10
    abs_table = absolute_noise_table(sc, abs_level)
    abs_best = min(abs_table, key=lambda k: abs_table[k]["mean"])
    lines = [
        f"## {sc.description or sc.name}", "",
        _headline(score, doc.get("seeds")), "",
        *([] if robust_best == best else [
            f"By the robust mean (median and IQR, blind to outliers) the {robust_best} leads "
            f"({_pct(robust[robust_best])} % against {_pct(robust[best])} % for the {best}), "
            "but some of its runs converge far off (its RMSE and 'converged' columns): it is "
            "the better input only where a wild fit is caught and the manoeuvre repeated.", ""]),
        "### Conditions", "",
        f"- Scenario `{sc.path}`; plant: "
        f"{case0.plant.get('description', case0.plant.get('kind'))}; truth: "
        f"{case0.truth['criterion']} LOES over {case0.truth['band_rad_s']} rad/s "
        f"(zeta {truth0['zeta']:.4f}, omega {truth0['omega_rad_s']:.4f} rad/s, tau "
        f"{truth0['tau_s']:.4f} s).",
        f"- Identifier: {case0.identify['method']}, band {case0.identify['band_rad_s']} rad/s, "
        f"{case0.identify['points']} points; {doc.get('seeds')} Monte Carlo runs per case, "
        f"seed {doc.get('seed')}.",
        f"- Equal duration: every record {case0.record['duration_s']:g} s at "
        f"{case0.record['rate_hz']:g} Hz, input from {case0.input['start_s']:g} s, the aircraft "
        "back at rest by the record's end (end terms off).",
        f"- Equal input energy: every input scaled to an input RMS of {inputs[0]['rms']:.4g} "
        "over the record, so the peaks differ (table below).", "",
        "| input | kind | ends at (s) | amplitude | peak | RMS | relative peak factor | "
        "on an actuator limit |", "|---|---|---|---|---|---|---|---|",
        *(f"| {r['label']} | {r['kind']} | {r['end_s']:.1f} | {r['amplitude']:.4g} | "
          f"{r['peak']:.4g} | {r['rms']:.4g} | {r['relative_peak_factor']:.3f} | "
          f"{_frac(limits.get(r['label']))} |"
          for r in inputs), "",
        "### Relative RMSE (%) per noise level", ""]
    for level, rows in sorted(table.items()):
        ref_row = rows.get(REFERENCE_LABEL)
        lines += [f"Noise {level:.2f}:", "",
                  f"| input | {_HEAD} | mean | vs 3211 | robust mean | converged |",
                  "|---|---|---|---|---|---|---|---|"]
        for label in sorted(rows, key=lambda k: rows[k]["mean"]):
            r = rows[label]
            vs = f"{r['mean'] / ref_row['mean']:.2f}" if ref_row else "-"
            lines.append(f"| {label} | " + " | ".join(_pct(r[k]) for k in _KEYS)
                         + f" | {_pct(r['mean'])} | {vs} | "
                         f"{_pct(r['robust'])} | {r['converged']} |")
        lines.append("")
    win_lines, _ = _winner_lines(table)
    lines += ["### Winner per noise level", "",
              "| noise | winner | its mean (%) | runner-up (mean %) | runner-up / winner | "
              "3211 / winner |", "|---|---|---|---|---|---|", *win_lines, "",
              "### Supplement: equal input energy at a fixed sensor noise (predicted)", "",
              f"Sensor noise std fixed at {abs_level:.2f} x RMS of the 3-2-1-1 record's clean "
              "output for every input (it does not grow with the manoeuvre); errors predicted by "
              "`bench.design.tune` (Fisher information of czt-eem-oem plus the noise-free bias), "
              "not Monte Carlo.", "",
              f"| input | {_HEAD} | mean | vs 3211 |", "|---|---|---|---|---|---|"]
    ref_abs = abs_table[REFERENCE_LABEL]["mean"]
    for label in sorted(abs_table, key=lambda k: abs_table[k]["mean"]):
        r = abs_table[label]
        lines.append(f"| {label} | " + " | ".join(_pct(r[k]) for k in _KEYS)
                     + f" | {_pct(r['mean'])} | {r['mean'] / ref_abs:.2f} |")
    lines += ["", f"Under this condition the best is the {abs_best}.", ""]
    summary = {"scenario": sc.name, "inputs": inputs,
               "relative_rmse": {str(k): v for k, v in table.items()}, "overall": score,
               "best": best, "overall_robust": robust, "best_robust": robust_best,
               "absolute_noise_predicted": {"level": abs_level, "table": abs_table,
                                            "best": abs_best}}
    return lines, summary


_PREAMBLE = [
    "# Which input to fly", "",
    "Each input kind flown on the same record length and with the same input energy, identified "
    "by the seed paper's method; the error of zeta, omega and tau against the MIL-STD-1797A "
    "truth at each output-noise level.", "",
    "- Noise: white Gaussian on the measured output, std = level x RMS of that record's clean "
    "output (the bench's definition, `bench.noise`): on a linear plant the input's size cancels, "
    "so the Monte Carlo compares the inputs' spectra at equal output signal-to-noise ratio. The "
    "supplement of each section holds the sensor noise fixed instead.",
    f"- Error: RMSE against the truth relative to the true value (tau: to max(tau, "
    f"{design.TAU_SCALE_S} s), so a near-zero delay does not dominate); 'mean' is the mean of "
    "the three. The bias of the LOES approximation counts: the noise 0.00 table is bias alone.",
    "- Robust mean: the same mean with sqrt((median - truth)^2 + (IQR / 1.349)^2) in place of "
    "the RMSE, blind to a few runs that converged far off (they inflate an RMSE).",
    "- Relative peak factor: (max - min) / (2 sqrt(2) RMS) over the active part of the input "
    "(1 for a sine; Morelli & Klein sec. 9.3).", ""]

def _reading(summaries) -> list[str]:
    lines = ["## Reading it", "",
             "- Compare each input's noise 0.00 table (the bias of the LOES approximation alone) "
             "with its noisy ones: where an input loses, it mostly loses to bias, and mostly in "
             "tau. A likely reason: the output-error fit weights the LOES mismatch by the "
             "input's spectrum, so its LOES is nearer the MIL-STD-1797A truth (equal weight per "
             "log-spaced frequency over the band) when the input spreads its energy more evenly "
             "over the band - unless the plant's mismatch is itself spread thinly there."]
    for summary in summaries:
        peaks = {r["label"]: r["peak"] for r in summary["inputs"]}
        if {"multisine (Schroeder)", "multisine (min peak)"} <= set(peaks):
            drop = 1 - peaks["multisine (min peak)"] / peaks["multisine (Schroeder)"]
            lines.append(f"- {summary['scenario']}: the optimised multisine phases lower the "
                         f"peak by {100 * drop:.0f} % against Schroeder's at the same energy "
                         "(what keeps an input off the actuator limits); their accuracies "
                         "differ little (tables above).")
    lines += ["- Rules of thumb (3-2-1-1 unit pulse 1.6 / omega, doublet 2.3 / omega) are "
              "designs for information about the mode at fixed input energy and fixed sensor "
              "noise: on the F-14, `loes-bench tune` under that criterion (objective "
              "relative-std on zeta and omega, equal energy, absolute noise) lands on them; on "
              "total error, bias included, shorter pulses do better (`bench.design.tune`).", ""]
    return lines


def write_report(studies, out_dir) -> Path:
    """Write ``inputs.md`` and ``inputs.json`` to ``out_dir`` from ``[(run document, scenario),
    ...]`` of input studies."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    lines, summaries = list(_PREAMBLE), []
    for doc, sc in studies:
        section, summary = _section(doc, sc)
        lines += section
        summaries.append(summary)
    lines += _reading(summaries)
    lines += ["Reproduce: `python -m bench.design.input_study "
              + " ".join(str(sc.path) for _, sc in studies) + f" --out {out_dir}`", ""]
    path = out_dir / "inputs.md"
    path.write_text("\n".join(lines))
    write_json(out_dir / "inputs.json", {"schema_version": 1, "studies": summaries})
    return path


def run_study(scenario_path, out_dir, seeds: int | None = None, workers: int | None = None):
    """Run one input study through the harness into ``out_dir``; returns (document, scenario)."""
    from bench.report import tables as report

    sc = scenario_mod.load(scenario_path)
    problems = input_energy_problems(sc)
    if problems:
        raise ScenarioError("\n".join(problems))
    out_dir = Path(out_dir)
    store = harness.open_store(sc, out_dir, resume=False, fresh=True)
    with store:
        harness.run_study(sc, seeds or sc.seeds, store,
                          workers=workers or harness.default_workers())
        doc = result_document(store)
        write_json(out_dir / "results.json", doc)
        report.write_report(store, out_dir, doc)
    return doc, sc


def run(scenario_paths, out_dir, seeds: int | None = None, workers: int | None = None) -> Path:
    """Run every study (each into ``out_dir/<name>``) and write ``out_dir/inputs.md``."""
    out_dir = Path(out_dir)
    studies = []
    for path in scenario_paths:
        sc = scenario_mod.load(path)
        studies.append(run_study(path, out_dir / sc.name, seeds, workers))
    return write_report(studies, out_dir)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.design.input_study",
                                description=__doc__.splitlines()[0])
    p.add_argument("scenarios", nargs="+")
    p.add_argument("--out", default="reports/inputs")
    p.add_argument("--seeds", type=int)
    p.add_argument("--workers", type=int)
    p.add_argument("--report-only", action="store_true",
                   help="rewrite inputs.md from the studies' results.json in --out")
    args = p.parse_args(argv)
    if args.report_only:
        studies = []
        for path in args.scenarios:
            sc = scenario_mod.load(path)
            doc = json.loads((Path(args.out) / sc.name / "results.json").read_text())
            studies.append((doc, sc))
        path = write_report(studies, args.out)
    else:
        path = run(args.scenarios, args.out, args.seeds, args.workers)
    for line in path.read_text().splitlines():
        if line.startswith("**Fly"):
            print(line, file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
