"""Reports people read, built from a study's store alone (tables, CSV, JSON, plots).

``write_report(store, out_dir)`` writes ``summary.md`` and ``summary.csv`` for every study, and
for ``[report] layout = "table2"`` also ``table2.md``, ``table2.csv``, ``table2.json`` laid out like
the seed paper's Table 2, with the paper's numbers beside the bench's and a verdict on its claims.
Plots (PNG and SVG): time histories of each excitation (the paper's Figs. 4-7) and a Bode overlay
of the high-order plant, the truth LOES and the identified LOES.

The Markdown reports are built as :mod:`bench.report.blocks` first; :func:`report_blocks` gives
the same blocks to the HTML page (``bench.report.page``), so both say the same thing.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from bench import forms
from bench.jsonio import write_json
from bench.noise import add_noise, run_rng
from bench.report.blocks import (
    Bullets,
    Heading,
    Image,
    Paragraph,
    Table,
    code,
    spans,
    strong,
    to_markdown,
)
from bench.report.labels import QUANTITIES, case_name
from bench.report.league import (
    ERROR_BAR_RANGE,
    few_seeds_caveat,
    headline,
    league,
    league_blocks,
    ranking_blocks,
    write_league_plot,
)
from bench.report.plotting import pyplot, save_figure
from bench.report.runs import acceptance_blocks, write_runs_csv
from bench.score.stats import std_rel_se
from bench.study.results import result_document
from bench.study.store import Store
from bench.turbulence import SEVERITIES

__all__ = ["write_report", "report_blocks", "PAPER_TABLE2", "PAPER_TABLE1", "TARGETS_30PCT"]

# Seed paper Table 2 (3-2-1-1 input): noise -> (zeta, omega rad/s, tau ms) proposed, traditional
PAPER_TABLE2 = {
    0.00: ((0.641, 1.034, 62.7), (0.641, 1.127, 60.8)),
    0.05: ((0.643, 1.033, 60.4), (0.701, 0.998, 59.4)),
    0.10: ((0.644, 1.032, 58.1), (0.779, 1.084, 90.8)),
    0.15: ((0.646, 1.031, 55.8), (0.812, 0.967, 99.4)),
    0.20: ((0.647, 1.030, 53.5), (0.677, 1.119, 15.8)),
    0.25: ((0.649, 1.029, 51.2), (0.584, 1.055, 59.4)),
    0.30: ((0.651, 1.028, 48.9), (0.441, 1.041, 110.2)),
}
# Seed paper Table 1 (no noise): input -> (zeta, omega rad/s, tau ms)
PAPER_TABLE1 = {"3211": (0.641, 1.034, 62.7), "sweep": (0.623, 1.039, 54.1)}
# Issue 2 acceptance at 30 % noise for czt-eem-oem: std of zeta, omega (rad/s), tau (s)
TARGETS_30PCT = {"zeta": 0.03, "omega_rad_s": 0.03, "tau_s": 0.015}
_PROPOSED, _TRADITIONAL = "czt-eem-oem", "fft-ls"


def _fmt(stat, key):
    if not stat or stat.get("mean") is None:
        return "n/a"
    k, d = QUANTITIES[key].scale, QUANTITIES[key].digits
    if stat.get("n", 2) < 2:  # one run has no scatter to show
        return f"{stat['mean'] * k:.{d}f} ± n/a"
    return f"{stat['mean'] * k:.{d}f} ± {stat['std'] * k:.{d}f}"


def _num(x, spec):
    return "n/a" if x is None else format(x, spec)


def _fmt_median(stat, key):
    if not stat or stat.get("median") is None:
        return "n/a"
    k, d = QUANTITIES[key].scale, QUANTITIES[key].digits
    return f"{stat['median'] * k:.{d}f} ({stat['iqr'] * k:.{d}f})"


def _conditions(doc) -> Bullets:
    items = [spans("Scenario ", code(doc["scenario"]), " (digest ", code(doc["scenario_digest"]),
                   f"), base seed {doc['seed']}, {doc['seeds']} Monte Carlo runs per case; run k "
                   "of a record draws its noise from ",
                   code("SeedSequence([seed, crc32(record_key), k])"), " (",
                   code("bench/noise.py"), ")."),
             "Noise: white Gaussian on the measured output, std = level x RMS of the clean "
             "output over the record; the same unit draws are scaled for every level and seen "
             "by both methods.",
             spans("Statistics over accepted runs only (the acceptance rule, below); ",
                   code("±"),
                   " is the Monte Carlo standard deviation.")]
    prov = doc.get("provenance") or {}
    pk = prov.get("packages", {})
    dirty = (" with uncommitted changes to bench/, models/ or scenarios/"
             if prov.get("uncommitted_changes") else "")
    items.append(spans("Made by commit ", code(prov.get("commit")),
                       f"{dirty}, Python {prov.get('python')}, "
                       + ", ".join(f"{k} {v}" for k, v in pk.items() if v)))
    return Bullets(items)


def _case_rows(doc):
    rows = []
    for c in doc["cases"]:
        row = {**c["params"], "runs": c["runs"], "converged": c["converged"],
               "seconds_per_run": c["seconds_per_run"]}
        for key in forms.of(c["truth"]).scored_names:
            st = c["stats"][key]
            row[f"truth_{key}"] = c["truth"][key]
            for f in ("mean", "std", "bias", "rmse", "std_error_mean", "error_bar_ratio",
                      "bias_in_se", *_ROBUST):
                row[f"{key}_{f}"] = st.get(f)
        row["truth_cost_J"] = c["truth"]["cost"]
        rows.append(row)
    return rows


def _write_csv(path, rows):
    if not rows:
        return
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)


_ROBUST = ("std_error_median", "robust_std", "error_bar_ratio_robust", "coverage_95", "clusters")


def _by_form(cases) -> list[tuple[forms.Form, list]]:
    """The cases grouped by their form (:func:`bench.forms.of` of their truth), in order."""
    groups: dict[str, tuple] = {}
    for c in cases:
        form = forms.of(c["truth"])
        groups.setdefault(form.name, (form, []))[1].append(c)
    return list(groups.values())


def _shown(key) -> str:
    """A quantity's short name with ``ms`` where a table shows it in ms (headers of truths)."""
    q = QUANTITIES[key]
    return f"{q.short} ms" if q.shown_unit == "ms" else q.short


def _value(x, key) -> str:
    q = QUANTITIES[key]
    return f"{x * q.scale:.{q.digits}f}"


def _cell(stat, key) -> str:
    """A summary cell: mean ± std, or the cluster sizes where the runs form several clusters
    (one mean would describe none of them)."""
    if stat and stat.get("clusters"):
        return (f"clusters {'/'.join(str(n) for n in stat['clusters'])} (median "
                f"{_value(stat['median'], key)})")
    return _fmt(stat, key)


def _ratios(st, keys, field) -> str:
    return "/".join(f"{st[k][field]:.2f}" if st[k].get(field) else "n/a" for k in keys)


def _coverages(st, keys) -> str:
    return "/".join(_num(None if st[k].get("coverage_95") is None
                         else 100 * st[k]["coverage_95"], ".0f") for k in keys)


def _summary_table(form, cases) -> Table:
    keys, head = form.scored_names, form.headline_names
    shorts = "/".join(QUANTITIES[k].short for k in head)
    rows = []
    for c in cases:
        t, st = c["truth"], c["stats"]
        rows.append([case_name(c), f"{c['runs']} ({c['converged']})",
                     " / ".join(_value(t[k], k) for k in head) + f" / {t['cost']:.2f}",
                     *(_cell(st[k], k) for k in keys), _ratios(st, head, "error_bar_ratio"),
                     _ratios(st, head, "error_bar_ratio_robust"), _coverages(st, head),
                     _num(c.get("fit_cost_ratio_median"), ".2f"),
                     _rest_text(c.get("rest_at_end")),
                     f"{1e3 * (c['seconds_per_run'] or 0):.1f}"])
    return Table(["case", "runs (conv.)", f"truth {' / '.join(_shown(k) for k in head)} / J",
                  *(QUANTITIES[k].label for k in keys), f"error-bar ratio {shorts}",
                  f"robust ratio {shorts}", f"coverage % {shorts}", "J / truth J (median)",
                  "end y / slope % peak", "ms/run"], rows)


def _summary_blocks(doc, title) -> list:
    """``summary.md``: conditions, the per-case table (one per form), error bars, plant
    diagnostics."""
    grouped = _by_form(doc["cases"])
    tables = []
    for form, cases in grouped:
        if len(grouped) > 1:
            tables.append(Heading(2, f"Form {form.name}: {form.description}"))
        tables.append(_summary_table(form, cases))
    out = [Heading(1, title or doc["scenario"]), _conditions(doc), *tables,
           Paragraph("Error-bar ratio = Monte Carlo std / mean reported standard error (1 = "
                     "honest); robust ratio = 1.4826 x median absolute deviation / median "
                     "reported standard error (blind to a few runaway fits); coverage = "
                     "fraction of runs whose estimate ± 1.96 standard errors covers the Monte "
                     "Carlo mean (95 for honest error bars, the bias apart). A quantity whose "
                     "runs form several clusters shows the cluster sizes instead of a mean "
                     "(bench/score/stats.py). J / truth J: the identified LOES's MIL-STD-1797A "
                     "mismatch against the plant's response over the truth's band, divided by "
                     "the truth's own J (1 = as good a match as the best LOES). End y / slope: the "
                     "clean record's output at its end and its slope x 1 s, in % of its peak "
                     "(bench/rest.py); a * marks a record not at rest (above 0.5 %): "
                     "frequency-domain fits see leakage from the missing tail."
                     + (f" {few_seeds_caveat(doc.get('seeds'))}"
                        if few_seeds_caveat(doc.get("seeds")) else "")),
           *_errorbar_blocks(doc), *_severity_blocks(doc)]
    infos = [(case_name(c), c.get("plant_info") or {}) for c in doc["cases"]]
    infos = [(label, i) for label, i in infos if i]
    if infos:
        items, seen = [], set()
        for label, info in infos:
            text = ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                             for k, v in info.items())
            if text not in seen:
                seen.add(text)
                items.append(f"{label}: {text}")
        out += [Paragraph("Plant diagnostics of the clean record (actuator limits, "
                          "excursions):"), Bullets(items)]
    return out


def _rest_text(rest) -> str:
    """The clean record's end against its peak (``bench.rest.end_of_record``), in %."""
    if not rest or rest.get("end_value_fraction") is None:
        return "n/a"
    mark = "" if rest.get("at_rest") else " *"
    return (f"{100 * rest['end_value_fraction']:.2g} / "
            f"{100 * rest['end_slope_fraction_1s']:.2g}{mark}")



def _errorbar_blocks(doc) -> list:
    """Per case and parameter: error-bar ratio, bias in its standard errors, CRLB efficiency;
    then the robust figures and the clusters."""
    out = [Heading(2, "Error bars and efficiency"),
           Paragraph(spans(
               "Per parameter: error-bar ratio r = Monte Carlo std / mean reported standard "
               "error; b = bias / (std / sqrt(n)); e = efficiency, Cramer-Rao lower bound of the "
               "record (time-domain output error, true noise variance, at the complex-LS LOES) / "
               "Monte Carlo std; e_band = the same with the bound of the record's DFT bins inside "
               "the identifier's band (the information a band-limited fit has to work with; a "
               "zoom transform on a finer grid also sees a little leakage from outside the band, "
               "so e_band may slightly exceed 1; ", code("bench/score/crlb.py"), ").",
               *((" " + few_seeds_caveat(doc.get("seeds")),)
                 if few_seeds_caveat(doc.get("seeds")) else ())))]
    inside = total = 0
    robust_tables, flagged = [], []
    for form, cases in _by_form(doc["cases"]):
        short = {k: QUANTITIES[k].short for k in form.scored_names}
        rows, robust_rows = [], []
        for c in cases:
            cells, robust = [], []
            for key in short:
                st = c["stats"][key]
                r = st.get("error_bar_ratio")
                if r is not None and st.get("std"):
                    total += 1
                    inside += ERROR_BAR_RANGE[0] <= r <= ERROR_BAR_RANGE[1]
                cells.append(f"{_num(r, '.2f')} / {_num(st.get('bias_in_se'), '+.1f')} / "
                             f"{_num(st.get('efficiency'), '.2f')} / "
                             f"{_num(st.get('band_efficiency'), '.2f')}")
                cov = st.get("coverage_95")
                robust.append(f"{_num(r, '.2f')} / {_num(st.get('error_bar_ratio_robust'), '.2f')}"
                              f" / {_num(None if cov is None else 100 * cov, '.0f')}"
                              + (f" / clusters {st['clusters']}" if st.get("clusters") else ""))
                if st.get("clusters"):
                    flagged.append(f"{case_name(c)}: {short[key]} {st['clusters']}")
            rows.append([case_name(c), *cells])
            robust_rows.append([case_name(c), *robust])
        out.append(Table(["case", *(f"{v} r / b / e / e_band" for v in short.values())], rows))
        robust_tables.append(Table(["case", *(f"{v} r / r_robust / cov. %"
                                              for v in short.values())], robust_rows))
    if total:
        out.append(Paragraph(f"Error-bar ratios within [{ERROR_BAR_RANGE[0]}, "
                             f"{ERROR_BAR_RANGE[1]}]: {inside} of {total} (cases with scatter)."))
    out += [Heading(3, "Robust honesty figures"),
            Paragraph(spans(
                "Per parameter: r = std / mean reported standard error; r_robust = 1.4826 x "
                "median absolute deviation / median reported standard error; cov. = per cent of "
                "runs whose estimate ± 1.96 standard errors covers the Monte Carlo mean; where "
                "the estimates form several clusters (a gap wider than 4 robust stds of the "
                "groups it parts, each at least 10 % of the runs and 10 runs; ",
                code("bench/score/stats.py"), "), their sizes.")),
            *robust_tables,
            Paragraph("Cases with clustered estimates (not summarised by one mean): "
                      + ("; ".join(flagged) if flagged else "none") + ".")]
    return out


def lateral_blocks(doc, evaluation) -> list:
    """MIL-F-8785C lateral-directional Levels of the cases whose form has lateral inputs
    (``bench.score.fq.lateral_levels``): the truth's Level per criterion and the share of runs
    at each Level; empty when no case has them."""
    rows = []
    for c, ev in zip(doc["cases"], evaluation, strict=True):
        lat = ev.get("lateral") or {}
        if not lat.get("level_fractions"):
            continue
        fr = lat["level_fractions"]
        criteria = ", ".join(f"{k} {v}" for k, v in lat["truth"]["criteria"].items())
        rows.append([case_name(c), f"{lat['category']} / {lat['class']}",
                     f"{lat['truth']['level']} ({criteria})",
                     *(f"{100 * fr[k]:.0f}" for k in ("1", "2", "3", "4", "no_fit"))])
    if not rows:
        return []
    return [Heading(2, "Flying qualities, lateral-directional (MIL-F-8785C)"),
            Paragraph(spans("Levels of the roll mode (T_R, 3.3.1.2 Table VII), roll time delay "
                            "(3.5.3) and Dutch roll (zeta_d, omega_d, zeta_d omega_d, 3.3.1.1 "
                            "Table VI) of MIL-F-8785C, as MIL-STD-1797A 4.5 and 4.6 use them (",
                            code("bench/score/lateral.py"), "): the truth LOES's, and the per "
                            "cent of runs at each Level (no fit: not converged or not finite).")),
            Table(["case", "category / class", "truth Level (criteria)", "Level 1 %",
                   "Level 2 %", "Level 3 %", "Level 4 %", "no fit %"], rows)]


# --- turbulence ------------------------------------------------------------------------------

_SEVERITY = "turbulence.severity"


def _short(x, key, sign="") -> str:
    """A scored quantity in its shown unit; runaway values (1e4 and more) in 3 digits."""
    q = QUANTITIES[key]
    v = x * q.scale
    return f"{v:{sign}.{q.digits}f}" if abs(v) < 1e4 else f"{v:{sign}.3g}"


def _ratio(x) -> str:
    return "n/a" if x is None else f"{x:.2f}" if 0.01 <= x < 100 else f"{x:.2g}"


def _severity_blocks(doc) -> list:
    """Studies with a ``turbulence.severity`` axis: std and bias of zeta, omega and tau against
    the severity, per method and the case's other keys (its input), their medians and
    interquartile ranges (blind to runaway fits), and the error-bar ratios."""
    cases = [c for c in doc["cases"] if _SEVERITY in c["params"]]
    if not cases:
        return []
    groups: dict[str, list] = {}
    for c in cases:
        rest = {k: v for k, v in c["params"].items()
                if k not in (_SEVERITY, "identify.method")}
        groups.setdefault(", ".join(f"{k}={v}" for k, v in rest.items()) or "base", []).append(c)
    keys = forms.of(cases[0]["truth"]).headline_names
    head = ["method", "severity", "runs (conv.)",
            *(f"{QUANTITIES[k].label} std / bias" for k in keys),
            *(f"{QUANTITIES[k].short} median (IQR)" for k in keys),
            "error-bar ratio " + "/".join(QUANTITIES[k].short for k in keys)]
    out = [Heading(2, "Turbulence: scatter and bias against severity"),
           Paragraph(spans(
               "Each run flies its own Dryden realisation (MIL-F-8785C 3.7; ",
               code("bench/turbulence.py"), ") drawn from the run's seed; run k has the same "
               "gust seed and the same unit noise at every severity. Bias is against the calm "
               "plant's MIL-STD-1797A truth (stick -> q). The noise level is relative to the "
               "calm record's RMS. Medians and interquartile ranges are blind to runaway fits. "
               "Error-bar ratio = Monte Carlo std / mean reported standard error. The "
               "Cramer-Rao bounds assume white output noise and are not reported in turbulence "
               "(coloured process noise)."))]
    for label, members in groups.items():
        order = {s: i for i, s in enumerate(SEVERITIES)}
        members = sorted(members, key=lambda c: (c["params"].get("identify.method", ""),
                                                 order.get(c["params"][_SEVERITY], 99)))
        rows = []
        for c in members:
            st = c["stats"]
            cells = []
            for k in keys:
                std, bias = st[k].get("std"), st[k].get("bias")
                cells.append("n/a" if std is None else
                             f"{_short(std, k)} / {_short(bias, k, '+')}")
            medians = ["n/a" if st[k].get("median") is None else
                       f"{_short(st[k]['median'], k)} ({_short(st[k]['iqr'], k)})" for k in keys]
            ratios = "/".join(_ratio(st[k].get("error_bar_ratio")) for k in keys)
            rows.append([c["params"].get("identify.method", ""), c["params"][_SEVERITY],
                         f"{c['runs']} ({c['converged']})", *cells, *medians, ratios])
        out += [Heading(3, label), Table(head, rows)]
    return out


# --- table 2 ---------------------------------------------------------------------------------

def _index(doc):
    """(excitation, noise, method) -> case."""
    out = {}
    for c in doc["cases"]:
        p = c["params"]
        exc = p.get("excitation", p.get("input.kind", "input"))
        out[(exc, round(float(p.get("noise.level", 0.0)), 4), p.get("identify.method"))] = c
    return out


def _claims(idx, excitations, levels, paper_reference=True):
    """The paper's claims checked against the numbers, one bullet each with the measurements.

    The absolute accuracy targets are the F-14's (issue 2); other plants get the comparative
    claims only (``paper_reference = false``)."""
    lines, table = [], []
    for exc in excitations:
        hi = max(levels)
        c30 = idx.get((exc, hi, _PROPOSED))
        if c30 and paper_reference:
            parts, ok_all = [], True
            for key, lim in TARGETS_30PCT.items():
                st = c30["stats"][key]
                std = st["std"]
                ok = std is not None and std <= lim
                ok_all &= ok
                k = QUANTITIES[key].scale
                part = f"{QUANTITIES[key].label} std {std * k:.4g} (target <= {lim * k:g}"
                if std and st.get("n", 0) > 1:
                    # the sample std's own scatter: +- 1.96 standard errors (kurtosis-aware)
                    half = 1.96 * std * std_rel_se(st.get("kurtosis"), st["n"])
                    part += (f"; 95 % interval {max(std - half, 0.0) * k:.4g} to "
                             f"{(std + half) * k:.4g}")
                if st.get("crlb_band_std"):
                    part += f"; in-band Cramer-Rao bound {st['crlb_band_std'] * k:.4g}"
                parts.append(part + ")")
            verdict = "holds" if ok_all else "does NOT hold"
            lines.append(spans(
                strong(f"{exc}, {hi:.0%} noise, {_PROPOSED}: accuracy target {verdict}"),
                ": " + "; ".join(parts) + ". The interval is the Monte Carlo std's own "
                f"uncertainty from {c30['stats']['tau_s'].get('n')} runs. The bound is the "
                "least scatter an unbiased estimator that uses the band's DFT bins can have on "
                "data from the LOES itself (", code("bench/score/crlb.py"), "); leakage into a "
                "finer zoom grid, the high-order plant's mismatch and the finite number of runs "
                "can put a measured std on either side of it."))
            table.append({"input": exc, "claim": "czt-eem-oem std within targets at 30%",
                          "holds": ok_all})
        worse = []
        for lev in levels:
            if lev < 0.10 - 1e-9:
                continue
            a, b = idx.get((exc, lev, _PROPOSED)), idx.get((exc, lev, _TRADITIONAL))
            # a std is None where a method has no accepted run to scatter (too few seeds)
            if (a and b and a["stats"]["tau_s"]["std"] is not None
                    and b["stats"]["tau_s"]["std"] is not None):
                worse.append((lev, b["stats"]["tau_s"]["std"] > a["stats"]["tau_s"]["std"],
                              b["stats"]["tau_s"]["std"] / max(a["stats"]["tau_s"]["std"],
                                                               1e-15)))
        if worse:
            ok = all(w for _, w, _ in worse)
            ratios = ", ".join(f"{lev:.0%}: {r:.2f}x" for lev, _, r in worse)
            lines.append(spans(
                strong(f"{exc}: traditional tau scatter larger than proposed at every level "
                       f">= 10%: {'holds' if ok else 'does NOT hold'}"),
                f" (std ratio fft-ls / czt-eem-oem: {ratios})."))
            table.append({"input": exc, "claim": "fft-ls tau std > czt-eem-oem tau std, >=10%",
                          "holds": ok})
        rm = []
        for lev in levels:
            a, b = idx.get((exc, lev, _PROPOSED)), idx.get((exc, lev, _TRADITIONAL))
            keys = forms.of(a["truth"]).headline_names if a else ()
            # an RMSE is None where a method has no accepted run (too few seeds)
            if a and b and lev > 0 and all(c["stats"][k]["rmse"] is not None
                                           for c in (a, b) for k in keys):
                ra = np.sqrt(sum((a["stats"][k]["rmse"] / a["truth"][k]) ** 2 for k in keys))
                rb = np.sqrt(sum((b["stats"][k]["rmse"] / b["truth"][k]) ** 2 for k in keys))
                rm.append(f"{lev:.0%}: {rb / ra:.1f}x")
        if rm:
            lines.append(f"{exc}: combined relative RMSE against the MIL-STD truth, fft-ls / "
                         f"czt-eem-oem: {', '.join(rm)}.")
    return lines, table


_TABLE2_PLOTS = (Image("time_histories.png", "time histories"), Image("bode.png", "Bode"))
_TABLE2_HEAD = ["noise", "proposed zeta", "proposed omega", "proposed tau ms", "traditional zeta",
                "traditional omega", "traditional tau ms"]


def _table2(doc, title, paper_reference=True) -> tuple[list, list[dict], dict]:
    """``table2.md`` as blocks (its two plots at the end), the CSV rows and the claims."""
    idx = _index(doc)
    excitations = list(dict.fromkeys(k[0] for k in idx))
    levels = sorted({k[1] for k in idx})
    intro = ("The seed paper's Table 2 (Cui, Han, Chen 2016) reproduced on the F-14 high-order "
             "model (eq. 20)." if paper_reference else
             spans("The seed paper's Table 2 layout on scenario ", code(doc["scenario"]), "."))
    out = [Heading(1, title or "Table 2"),
           Paragraph(spans(intro, " Each cell: mean ± standard deviation over the Monte Carlo "
                           "runs. ", code("czt-eem-oem"), " is the paper's method (\"proposed\"), ",
                           code("fft-ls"), " the traditional FFT + MIL-STD-1797A least-squares "
                           "fit.")),
           Heading(2, "Conditions"), _conditions(doc)]
    rows = []
    for exc in excitations:
        any_case = next(c for k, c in idx.items() if k[0] == exc)
        t, cl = any_case["truth"], any_case["truth_complex_ls"]
        form = forms.of(t)
        out += [Heading(2, f"Input: {exc}"),
                Paragraph(f"Truth (MIL-STD-1797A best match, {t.get('points')} log-spaced points "
                          f"over {t.get('band_rad_s')} rad/s, J = {t['cost']:.2f}): zeta "
                          f"{t['zeta']:.3f}, omega {t['omega_rad_s']:.3f} rad/s, tau "
                          f"{1e3 * t['tau_s']:.1f} ms, 1/T_theta2 "
                          f"{t['inv_t_theta2_rad_s']:.3f} rad/s.")]
        if cl:
            out.append(Paragraph(
                f"Complex least-squares LOES (what output error converges to with perfect data "
                f"on this input's spectrum): zeta {cl['zeta']:.3f}, omega "
                f"{cl['omega_rad_s']:.3f} rad/s, tau {1e3 * cl['tau_s']:.1f} ms (its J "
                f"{cl['cost']:.2f}). The difference from the MIL-STD truth is the LOES "
                "approximation, not noise."))
        paper = paper_reference and exc == "3211"
        head = _TABLE2_HEAD + (["paper proposed (zeta, omega, tau)", "paper traditional"]
                               if paper else [])
        mean_rows = []
        for lev in levels:
            a, b = idx.get((exc, lev, _PROPOSED)), idx.get((exc, lev, _TRADITIONAL))
            cells = [f"{lev:.0%}"]
            for c in (a, b):
                for key in form.headline_names:
                    cells.append(_fmt(c["stats"][key], key) if c else "n/a")
            if paper and lev in PAPER_TABLE2:
                pp, pt = PAPER_TABLE2[lev]
                cells += [f"{pp[0]}, {pp[1]}, {pp[2]}", f"{pt[0]}, {pt[1]}, {pt[2]}"]
            elif paper:
                cells += ["", ""]
            mean_rows.append(cells)
            for c, m in ((a, _PROPOSED), (b, _TRADITIONAL)):
                if c:
                    row = {"input": exc, "noise_level": lev, "method": m, "runs": c["runs"],
                           "converged": c["converged"]}
                    for key in form.scored_names:
                        for f in ("mean", "std", "median", "iqr", "bias", "rmse",
                                  "error_bar_ratio"):
                            row[f"{key}_{f}"] = c["stats"][key].get(f)
                        row[f"truth_{key}"] = c["truth"][key]
                    rows.append(row)
        median_rows = []
        for lev in levels:
            cells = [f"{lev:.0%}"]
            for c in (idx.get((exc, lev, _PROPOSED)), idx.get((exc, lev, _TRADITIONAL))):
                for key in form.headline_names:
                    cells.append(_fmt_median(c["stats"][key], key) if c else "n/a")
            median_rows.append(cells)
        conv = [f"{m} at {lev:.0%}: {c['converged']}/{c['runs']}"
                for (e, lev, m), c in idx.items() if e == exc and c["converged"] < c["runs"]]
        out += [Table(head, mean_rows),
                Paragraph("Medians (interquartile range) of the same runs, blind to runaway "
                          "fits:"),
                Table(_TABLE2_HEAD, median_rows),
                Paragraph("Runs not converged (excluded from the statistics): "
                          + (", ".join(conv) if conv else "none") + ".")]
        wild = []
        for (e, lev, m), c in idx.items():
            st = c["stats"]["omega_rad_s"]
            if e == exc and st.get("iqr") and st["std"] > 5 * st["iqr"]:
                wild.append(f"{m} at {lev:.0%} (omega median {st['median']:.3f}, IQR "
                            f"{st['iqr']:.3f})")
        if wild:
            out.append(Paragraph("Converged runs with outliers that dominate mean ± std (std > 5 "
                                 "x interquartile range): " + ", ".join(wild) + "; the CSV has "
                                 "medians and IQRs."))
        if paper_reference and exc in PAPER_TABLE1:
            z, w, tau = PAPER_TABLE1[exc]
            out.append(Paragraph(f"Paper Table 1 (no noise, {exc}): zeta {z}, omega {w} rad/s, "
                                 f"tau {tau} ms."))
    claims, claim_rows = _claims(idx, excitations, levels, paper_reference)
    out += [Heading(2, "Does the paper's claim hold here?"), Bullets(claims)]
    if paper_reference:
        out.append(Paragraph("Differences from the paper's own numbers in the no-noise row come "
                             "from what the paper leaves open (input timing, record length, grid, "
                             "treatment of the hold, the traditional method's exact form); see "
                             "README."))
    out += _TABLE2_PLOTS
    return out, rows, {"claims": claim_rows}


def _report_settings(meta) -> tuple[str, str, bool]:
    """``[report]`` layout, title and paper_reference of a study."""
    rep = meta.get("report") or {}
    return rep.get("layout", "cases"), rep.get("title", ""), rep.get("paper_reference", True)


def report_blocks(store: Store, doc: dict | None = None) -> list:
    """The study's main report as :mod:`bench.report.blocks`: those of ``table2.md`` (its plots
    included) for ``[report] layout = "table2"``, of ``summary.md`` otherwise.

    ``doc`` is ``bench.study.results.result_document(store)``, computed when not given.
    """
    doc = doc or result_document(store)
    layout, title, paper_reference = _report_settings(store.meta())
    table = league(store, doc)
    lead, ranked = _opening(doc, table, layout, paper_reference)
    comparison = league_blocks(table)
    if layout == "table2":
        blocks = _table2(doc, title, paper_reference)[0]
        return [blocks[0], *ranked, *blocks[1:], *acceptance_blocks(doc), *comparison]
    summary = _summary_blocks(doc, title)
    return [summary[0], *_verdict_blocks(lead), *ranked, Heading(2, "Conditions and cases"),
            *summary[1:], *acceptance_blocks(doc), *comparison]


def _opening(doc, table, layout, paper_reference) -> tuple[list, list]:
    """The answer a report opens with: the verdict's items (the paper's claims, the league's
    headline, a caveat under :data:`bench.report.league.FEW_SEEDS` seeds) and the ranking."""
    lead = list(_table2_claims(doc, paper_reference) if layout == "table2" else [])
    lead += headline(table)
    if lead and few_seeds_caveat(doc.get("seeds")):
        lead.append(spans(few_seeds_caveat(doc.get("seeds"))))
    return lead, ranking_blocks(table)


def _verdict_blocks(lead) -> list:
    return [Heading(2, "Verdict"), Bullets(tuple(lead))] if lead else []


# --- plots -----------------------------------------------------------------------------------

def _time_histories(store, doc, out_dir) -> list[Path]:
    plt = pyplot()
    meta = store.meta()
    by_record = {}
    for c in store.cases():
        by_record.setdefault(c["record_key"], c)
    if not by_record:
        return []
    fig, axes = plt.subplots(2, len(by_record), figsize=(6 * len(by_record), 5), squeeze=False)
    for col, (key, c) in enumerate(by_record.items()):
        arr = store.arrays(f"record/{key}")
        if arr is None:
            continue
        t, u, y = arr["time_s"], arr["inputs"], arr["outputs"]
        levels = sorted({float(cc["params"].get("noise.level", 0.0)) for cc in store.cases()
                         if cc["record_key"] == key})
        noisy_level = max(levels)
        _, y_noisy = add_noise(run_rng(meta["seed"], key, 0), u, y, noisy_level)
        name = c["params"].get("excitation", c["params"].get("input.kind", ""))
        axes[0, col].step(t, u, where="post", color="k", lw=1)
        axes[0, col].set_title(f"input: {name}")
        axes[0, col].set_ylabel("stick")
        axes[1, col].plot(t, y_noisy, color="0.6", lw=0.7, label=f"measured, {noisy_level:.0%} "
                          "noise (run 0)")
        axes[1, col].plot(t, y, color="C0", lw=1.3, label="clean")
        axes[1, col].set_ylabel(", ".join(forms.of(c["truth"]).outputs))
        axes[1, col].set_xlabel("time (s)")
        axes[1, col].legend(fontsize=8)
    fig.suptitle("Time histories (the seed paper's Figs. 4-7)")
    return save_figure(fig, out_dir, "time_histories", tight=True)


def _median_theta(runs, form):
    ok = [r for r in runs if r["converged"] and r["estimate"]]
    if not ok:
        return None
    return np.median(np.array([[r["estimate"][k] for k in form.params] for r in ok]), axis=0)


def _bode(store, doc, out_dir) -> list[Path]:
    plt = pyplot()
    cases = store.cases()
    if not cases:
        return []
    arr = store.arrays(f"plant/{cases[0]['case_index']}")
    if arr is None:
        return []
    w = arr["omega_rad_s"]
    h = np.atleast_2d(arr["re"] + 1j * arr["im"])[0]  # the form's first output
    form = forms.of(cases[0]["truth"])
    truth = np.array([cases[0]["truth"][k] for k in form.params])
    fig, (ax_g, ax_p) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)

    def draw(g, label, **kw):
        ax_g.semilogx(w, 20 * np.log10(np.abs(g)), label=label, **kw)
        ax_p.semilogx(w, np.degrees(np.unwrap(np.angle(g))), **kw)

    draw(h, "high-order plant", color="k", lw=2)
    draw(form.response(truth, w)[0], "truth LOES (MIL-STD-1797A)", color="C2", ls="--")
    hi = max(float(c["params"].get("noise.level", 0.0)) for c in cases)
    for c in cases:
        if float(c["params"].get("noise.level", 0.0)) != hi:
            continue
        c_form = forms.of(c["truth"])
        theta = _median_theta(store.runs(c["case_index"]), c_form)
        if theta is not None and c_form is form:
            label = f"{case_name(c)} (median)"
            draw(form.response(theta, w)[0], label, lw=1)
    ax_g.set_ylabel("gain (dB)")
    ax_p.set_ylabel("phase (deg)")
    ax_p.set_xlabel("frequency (rad/s)")
    ax_g.legend(fontsize=7)
    ax_g.grid(True, which="both", alpha=0.3)
    ax_p.grid(True, which="both", alpha=0.3)
    fig.suptitle("Bode: plant, truth LOES and identified LOES at the highest noise level")
    return save_figure(fig, out_dir, "bode", tight=True)


REPORT_STEPS = 6
"""Steps of :func:`write_report` its ``progress`` counts: the flying-qualities evaluation, the
tables, the league plot, the time histories, the Bode plot, the flying-qualities plots with the
HTML page."""


def write_report(store: Store, out_dir, doc: dict | None = None, progress=None) -> list[Path]:
    """Write the study's report files into ``out_dir``; returns the paths written.
    ``progress()`` is called after each of :data:`REPORT_STEPS` steps."""
    step = progress or (lambda: None)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    doc = doc or result_document(store)
    layout, title, paper_reference = _report_settings(store.meta())
    written = []
    table = league(store, doc)
    comparison = league_blocks(table)
    from bench.report.page import level_blocks
    from bench.score import fq

    evaluation = fq.evaluate_study(store)
    step()
    lead, ranked = _opening(doc, table, layout, paper_reference)
    opening = _verdict_blocks(lead) + ranked
    summary = _summary_blocks(doc, title)
    # the details, after the answer
    main = summary[1:] + acceptance_blocks(doc) + comparison + lateral_blocks(doc, evaluation)
    summary_md = [summary[0], *opening, Heading(2, "Conditions and cases"), *main]
    p = out_dir / "summary.md"
    p.write_text(to_markdown(summary_md + level_blocks(evaluation)))  # the HTML: as tables
    written.append(p)
    _write_csv(out_dir / "summary.csv", _case_rows(doc))
    written += [out_dir / "summary.csv", write_runs_csv(store, out_dir)]
    if layout == "table2":
        main, rows, claims = _table2(doc, title, paper_reference)
        # its title, the ranking, then the tables (report_blocks)
        (out_dir / "table2.md").write_text(to_markdown([main[0], *ranked, *main[1:],
                                                        *acceptance_blocks(doc),
                                                        *comparison]))
        main = main[1:] + acceptance_blocks(doc) + comparison
        _write_csv(out_dir / "table2.csv", rows)
        write_json(out_dir / "table2.json",
                   {"schema_version": 1, "scenario": doc["scenario"], "rows": rows, **claims})
        written += [out_dir / "table2.md", out_dir / "table2.csv", out_dir / "table2.json"]
    step()
    written += write_league_plot(table, out_dir)
    step()
    written += _time_histories(store, doc, out_dir)
    step()
    written += _bode(store, doc, out_dir)
    step()
    written += _flying_qualities(store, out_dir, doc, main, lead, evaluation, written, ranked)
    step()
    return written


def _table2_claims(doc, paper_reference) -> list:
    idx = _index(doc)
    excitations = list(dict.fromkeys(k[0] for k in idx))
    lines = _claims(idx, excitations, sorted({k[1] for k in idx}), paper_reference)[0]
    return [spans(line) for line in lines]


def _flying_qualities(store, out_dir, doc, main, lead, evaluation, made, ranked=()
                      ) -> list[Path]:
    """MIL-STD-1797A verdicts per case (truth and level fractions, ``evaluation``), their charts,
    and the self-contained HTML report of the study, with the ``main`` report blocks as its
    summary and every plot of the run embedded (``made``: the files written before)."""
    from bench.report import fq_plots
    from bench.report.page import write_html

    p = out_dir / "fq.json"
    write_json(p, {"schema_version": 1, "scenario": doc["scenario"], "cases": evaluation})
    written = [p, *fq_plots.write_fq_plots(store, out_dir, evaluation)]
    written.append(write_html(store, out_dir, doc, main, evaluation,
                              plots=[q for q in (*made, *written) if q.suffix == ".png"],
                              lead=lead, ranking=ranked))
    return written
