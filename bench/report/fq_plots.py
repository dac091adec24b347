"""Flying-qualities plots of a study, from its store alone (PNG and SVG side by side).

Four plots, one function each, each returning the paths it wrote:

- :func:`cap_zeta_plot`: CAP against zeta_sp, the Level boxes of MIL-F-8785C Table IV (damping)
  and Figures 1-3 (CAP), as used by MIL-STD-1797A 4.2.1.2, one point per run;
- :func:`tau_plot`: equivalent time delay per run against the 0.10 / 0.20 / 0.25 s limits
  (MIL-STD-1797A 4.2.1.2, numbers of MIL-F-8785C 3.5.3);
- :func:`bode_envelope_plot`: plant, truth LOES and identified (median) LOES, with the
  MIL-STD-1797A Appendix A envelopes of maximum unnoticeable added dynamics drawn around the
  truth LOES, and the mismatch plant / LOES of every LOES against the envelopes themselves;
- :func:`level_fraction_plot`: fraction of runs at each Level, per noise level and method.

Panels: cases are grouped by their parameters other than ``noise.level`` and ``identify.method``
(for Table 2, the excitation), and by flight-phase category. Files are reproducible: SVG without
a date and with a fixed hash salt; PNG carries no date.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from bench import loes
from bench.report.plotting import pyplot, render_parallel, save_figure
from bench.score import fq
from bench.score.verdict import (
    _CAP_LIMITS,
    _DAMPING_LIMITS,
    _TIME_DELAY_MAX_S,
    _cap_table,
    mismatch_envelopes,
)

__all__ = ["cap_zeta_plot", "tau_plot", "bode_envelope_plot", "level_fraction_plot",
           "write_fq_plots", "PLOT_NAMES"]

PLOT_NAMES = ("fq_cap_zeta", "fq_tau", "fq_bode_envelopes", "fq_levels")
_LEVEL_COLOURS = {"1": "#4caf50", "2": "#ffc107", "3": "#ff7043", "4": "#b71c1c",
                  fq.NO_FIT: "#9e9e9e"}
_SHARE_LABELS = {"4": "worse than Level 3", fq.NO_FIT: "no fit (not converged)"}
_BOX_COLOURS = {1: "#c8e6c9", 2: "#fff9c4", 3: "#ffe0b2"}
_SWEEP_KEYS = ("noise.level", "identify.method")


def _method(case: dict) -> str:
    return str(case["params"].get("identify.method", "method"))


def _noise(case: dict) -> float:
    return round(float(case["params"].get("noise.level", 0.0)), 4)


def _case_name(case: dict) -> str:
    """The case's parameters other than the noise level, comma-separated values."""
    return ", ".join(str(v) for k, v in case["params"].items() if k != "noise.level")


def _rest(case: dict) -> str:
    """The values of the case's parameters other than noise level and method."""
    return ", ".join(str(v) for k, v in case["params"].items() if k not in _SWEEP_KEYS)


def _panels(evaluation: list[dict]) -> dict[str, list[dict]]:
    """Judged cases grouped by their other parameters and category, in case order."""
    panels: dict[str, list[dict]] = {}
    for ev in evaluation:
        if ev.get("skipped"):
            continue
        rest = _rest(ev)
        key = f"{rest + ', ' if rest else ''}Category {ev['category']}"
        panels.setdefault(key, []).append(ev)
    return panels


def _method_colours(evaluation: list[dict]) -> dict[str, str]:
    methods = list(dict.fromkeys(_method(ev) for ev in evaluation))
    return {m: f"C{i}" for i, m in enumerate(methods)}


def _empty(out_dir, name: str, message: str) -> list[Path]:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 1.5), layout="constrained")
    ax.axis("off")
    ax.text(0.5, 0.5, message, ha="center", va="center", wrap=True)
    return save_figure(fig, out_dir, name)


def _grid(n: int, width: float, height: float):
    plt = pyplot()
    fig, axes = plt.subplots(n, 1, figsize=(width, height * n), squeeze=False,
                             layout="constrained")
    return fig, axes[:, 0]


# --- (a) CAP vs zeta -------------------------------------------------------------------------
def _level_boxes(ax, category: str, zeta_max: float, cap_lim: tuple[float, float]):
    for level in (3, 2, 1):
        z_lo, z_hi = _DAMPING_LIMITS[category][level]
        box = _CAP_LIMITS[category][level]
        z_hi, c_hi = min(z_hi, zeta_max), min(box.cap_max, cap_lim[1])
        ax.fill_between([z_lo, z_hi], box.cap_min, c_hi, color=_BOX_COLOURS[level], zorder=0,
                        label=f"Level {level}")
        ax.plot([z_lo, z_hi, z_hi, z_lo, z_lo], [box.cap_min, box.cap_min, c_hi, c_hi,
                box.cap_min], color="0.5", lw=0.6, zorder=1)


def _floors_note(category: str, aircraft_class: str | None = None) -> str:
    floors = []
    for level, box in _CAP_LIMITS[_cap_table(category, aircraft_class)].items():
        parts = [f"omega_sp >= {box.omega_min_rad_s:g} rad/s" if box.omega_min_rad_s else "",
                 f"n/alpha >= {box.n_alpha_min_g_per_rad:g} g/rad"
                 if box.n_alpha_min_g_per_rad else ""]
        if any(parts):
            floors.append(f"L{level} " + ", ".join(p for p in parts if p))
    return ("floors not drawn: " + "; ".join(floors)) if floors else "no omega_sp or n/alpha floor"


def _run_points(store, ev: dict) -> list[dict]:
    fc = ev["flight_condition"]
    out = []
    for r in store.runs(ev["case_index"]):
        if r["converged"]:
            j = fq.judge(r["estimate"], fc)
            if j["level"] is not None and j["cap"] is not None and j["zeta"] is not None:
                out.append(j)  # an unstable / non-minimum-phase fit has no point here
    return out


def cap_zeta_plot(store, out_dir, evaluation: list[dict] | None = None) -> list[Path]:
    """CAP (log axis) against zeta_sp, Level boxes of the case's category, one point per run.

    Boxes: damping limits of MIL-F-8785C Table IV and CAP limits of Figures 1-3, as used by
    MIL-STD-1797A 4.2.1.2 (``bench.score.verdict``); the omega_sp and n/alpha floors of the figures
    cannot be drawn on these axes and are named under each panel. A run is filled when its
    overall verdict (every criterion, floors and time delay included) is Level 1, hollow
    otherwise; colour per method; the truth LOES is a black star.

    Returns
    -------
    list of pathlib.Path
        ``fq_cap_zeta.png`` (and ``.svg`` on request, ``plotting.figure_formats``) in ``out_dir``.
    """
    evaluation = evaluation if evaluation is not None else fq.evaluate_study(store)
    panels = _panels(evaluation)
    if not panels:
        return _empty(out_dir, "fq_cap_zeta", "No case has a flight condition: no verdict.")
    colours = _method_colours(evaluation)
    fig, axes = _grid(len(panels), 7.5, 4.6)
    for ax, (title, cases) in zip(axes, panels.items(), strict=True):
        category = cases[0]["category"]
        points = {ev["case_index"]: _run_points(store, ev) for ev in cases}
        zetas = [p["zeta"] for pts in points.values() for p in pts]
        # the axis shows the level boxes and 98 % of the runs; runaway fits are counted instead
        zeta_max = max(2.2, float(np.percentile(zetas, 98)) if zetas else 0.0) * 1.05
        cap_lim = (0.03, 30.0)
        off = sum(p["zeta"] > zeta_max or not cap_lim[0] <= p["cap"] <= cap_lim[1]
                  for pts in points.values() for p in pts)
        off += sum(ev.get("judged", 0) - len(points[ev["case_index"]]) for ev in cases)
        _level_boxes(ax, category, zeta_max, cap_lim)
        for ev in cases:
            pts = points[ev["case_index"]]
            colour = colours[_method(ev)]
            for filled in (True, False):
                sel = [p for p in pts if (p["level"] == 1) == filled]
                ax.scatter([p["zeta"] for p in sel], [p["cap"] for p in sel], s=12,
                           facecolors=colour if filled else "none", edgecolors=colour,
                           linewidths=0.7, alpha=0.6, zorder=3)
        truth = cases[0]["truth"]
        if truth["level"] is not None:
            ax.scatter([truth["zeta"]], [truth["cap"]], marker="*", s=160, color="k", zorder=4,
                       label=f"truth LOES (Level {truth['level']})")
        for method, colour in colours.items():
            ax.scatter([], [], s=12, color=colour, label=method)
        ax.set_yscale("log")
        ax.set_xlim(0.0, zeta_max)
        ax.set_ylim(*cap_lim)
        ax.set_xlabel("zeta_sp")
        ax.set_ylabel("CAP = omega_sp^2 / (n/alpha)  (1/(g s^2))")
        off_note = f"; {off} runs off the chart" if off else ""
        # wrapped to the panel's width (7.5 in at 8 pt: ~110 characters a line)
        note = textwrap.fill(_floors_note(category, cases[0].get("class")), 100)
        ax.set_title(f"{title}{off_note}\n{note}", fontsize=8)
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(True, which="both", alpha=0.2)
    fig.suptitle("CAP vs damping: MIL-F-8785C 3.2.2.1.2 Table IV, 3.2.2.1.1 Figures 1-3\n"
                 "(filled: run at Level 1 overall)", fontsize=10)
    return save_figure(fig, out_dir, "fq_cap_zeta")


# --- (b) time delay ---------------------------------------------------------------------------
def tau_plot(store, out_dir, evaluation: list[dict] | None = None) -> list[Path]:
    """Equivalent time delay of every run, per noise level and method, against its limits.

    Limits 0.10 / 0.20 / 0.25 s for Levels 1 / 2 / 3 (MIL-STD-1797A 4.2.1.2, numbers of
    MIL-F-8785C 3.5.3); the truth LOES's delay is the green line.

    Returns
    -------
    list of pathlib.Path
        ``fq_tau.png`` (and ``.svg`` on request) in ``out_dir``.
    """
    evaluation = evaluation if evaluation is not None else fq.evaluate_study(store)
    panels = _panels(evaluation)
    if not panels:
        return _empty(out_dir, "fq_tau", "No case has a flight condition: no verdict.")
    colours = _method_colours(evaluation)
    methods = list(colours)
    jitter = np.random.default_rng(0)
    fig, axes = _grid(len(panels), 7.5, 3.6)
    for ax, (title, cases) in zip(axes, panels.items(), strict=True):
        noises = sorted({_noise(ev) for ev in cases})
        width = 0.8 / len(methods)
        for ev in cases:
            taus = [1e3 * p["tau_s"] for p in _run_points(store, ev)]
            x0 = noises.index(_noise(ev)) - 0.4 + width * (methods.index(_method(ev)) + 0.5)
            x = x0 + jitter.uniform(-0.35, 0.35, len(taus)) * width
            ax.scatter(x, taus, s=9, color=colours[_method(ev)], alpha=0.6, zorder=3)
        for level, tau_max_s in _TIME_DELAY_MAX_S.items():
            ax.axhline(1e3 * tau_max_s, color=_LEVEL_COLOURS[str(level + 1)], ls="--", lw=1,
                       label=f"Level {level} limit {tau_max_s:.2f} s")
        ax.axhline(1e3 * cases[0]["truth"]["tau_s"], color="green", lw=1.2, label="truth LOES")
        for method, colour in colours.items():
            ax.scatter([], [], s=9, color=colour, label=method)
        ax.set_xticks(range(len(noises)), [f"{n:.0%}" for n in noises])
        ax.set_xlabel("output noise level")
        ax.set_ylabel("tau_e (ms)")
        ax.set_ylim(bottom=0.0)
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7, loc="upper left", ncol=2)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle("Equivalent time delay per run (MIL-F-8785C 3.5.3, Table XIV)")
    return save_figure(fig, out_dir, "fq_tau")


# --- (c) Bode with envelopes -----------------------------------------------------------------
def _bode_cases(store) -> list[dict]:
    """Cases with the first case's truth, at its highest noise level."""
    cases = store.cases()
    if not cases:
        return []
    same = [c for c in cases if c["truth"] == cases[0]["truth"]]
    top = max(_noise(c) for c in same)
    return [c for c in same if _noise(c) == top]


def bode_envelope_plot(store, out_dir, evaluation: list[dict] | None = None) -> list[Path]:
    """Bode of plant, truth LOES and identified LOES, with the allowable-mismatch envelopes.

    Upper two panels: gain and phase of the plant (stored response), of the truth LOES and of
    the identified LOES (median of the converged runs) of each case at the highest noise
    level; the shaded band is the truth LOES times the MIL-STD-1797A Appendix A envelopes, i.e.
    where the plant must lie for the truth LOES to be an unnoticeable approximation. Lower two
    panels: the mismatch plant / LOES in dB and deg of every LOES drawn, against the envelopes
    themselves, which is what :func:`bench.score.verdict.within_envelopes` checks.

    Returns
    -------
    list of pathlib.Path
        ``fq_bode_envelopes.png`` (and ``.svg`` on request) in ``out_dir``.
    """
    del evaluation  # the plot needs the stored responses only; kept for a uniform signature
    cases = _bode_cases(store)
    response = fq.plant_response(store, cases[0]["case_index"]) if cases else None
    if response is None:
        return _empty(out_dir, "fq_bode_envelopes", "No plant frequency response stored.")
    if any(k not in cases[0]["truth"] for k in loes.PARAMS):
        return _empty(out_dir, "fq_bode_envelopes", "The MIL-STD-1797A mismatch envelopes "
                      "are drawn around a pitch LOES; this study's form has none.")
    w, h = response
    env = mismatch_envelopes(w)
    plt = pyplot()
    fig, (ax_g, ax_p, ax_dg, ax_dp) = plt.subplots(4, 1, figsize=(7.5, 11), sharex=True,
                                                   layout="constrained")
    truth_theta = np.array([cases[0]["truth"][k] for k in loes.PARAMS])
    g_truth = loes.response(truth_theta, w)
    gain_t, phase_t = 20 * np.log10(np.abs(g_truth)), np.degrees(np.unwrap(np.angle(g_truth)))
    ax_g.fill_between(w, gain_t + env["gain_lower_db"], gain_t + env["gain_upper_db"],
                      color="0.85", label="envelopes around truth LOES")
    ax_p.fill_between(w, phase_t + env["phase_lower_deg"], phase_t + env["phase_upper_deg"],
                      color="0.85")
    curves = [("high-order plant", h, {"color": "k", "lw": 2})]
    curves.append(("truth LOES (MIL-STD-1797A)", g_truth, {"color": "C2", "ls": "--"}))
    colours = _method_colours(cases)
    others = list(dict.fromkeys(_rest(c) for c in cases))
    for c in cases:
        theta = fq.median_theta(store.runs(c["case_index"]))
        if theta is not None:
            style = ("-", "-.", ":", "--")[others.index(_rest(c)) % 4]
            curves.append((f"{_case_name(c)} (median)", loes.response(theta, w),
                           {"color": colours[_method(c)], "lw": 1.2, "ls": style}))
    for label, g, style in curves:
        ax_g.semilogx(w, 20 * np.log10(np.abs(g)), label=label, **style)
        ax_p.semilogx(w, np.degrees(np.unwrap(np.angle(g))), **style)
        if g is not h:
            ratio = h / g
            ax_dg.semilogx(w, 20 * np.log10(np.abs(ratio)), **style)
            ax_dp.semilogx(w, np.degrees(np.angle(ratio)), **style)
    for ax, lo, hi in ((ax_dg, "gain_lower_db", "gain_upper_db"),
                       (ax_dp, "phase_lower_deg", "phase_upper_deg")):
        ax.semilogx(w, env[lo], color="r", lw=1, label="envelope")
        ax.semilogx(w, env[hi], color="r", lw=1)
    ax_g.set_ylabel("gain (dB)")
    ax_p.set_ylabel("phase (deg)")
    ax_dg.set_ylabel("plant / LOES gain (dB)")
    ax_dp.set_ylabel("plant / LOES phase (deg)")
    ax_dp.set_xlabel("frequency (rad/s)")
    ax_g.legend(fontsize=6)
    ax_dg.legend(fontsize=7)
    for ax in (ax_g, ax_p, ax_dg, ax_dp):
        ax.grid(True, which="both", alpha=0.3)
    fig.suptitle("Plant, truth and identified LOES with the MIL-STD-1797A mismatch envelopes\n"
                 f"(identified: median run at {_noise(cases[0]):.0%} noise)", fontsize=10)
    return save_figure(fig, out_dir, "fq_bode_envelopes")


# --- (d) level fractions ----------------------------------------------------------------------
def level_fraction_plot(store, out_dir, evaluation: list[dict] | None = None) -> list[Path]:
    """Stacked bars of the fraction of runs at each Level, per noise level, one panel per method.

    Returns
    -------
    list of pathlib.Path
        ``fq_levels.png`` (and ``.svg`` on request) in ``out_dir``.
    """
    evaluation = evaluation if evaluation is not None else fq.evaluate_study(store)
    panels = _panels(evaluation)
    if not panels:
        return _empty(out_dir, "fq_levels", "No case has a flight condition: no verdict.")
    methods = list(_method_colours(evaluation))
    plt = pyplot()
    fig, axes = plt.subplots(len(panels), len(methods), squeeze=False, sharey=True,
                             figsize=(4.2 * len(methods), 3.2 * len(panels) + 0.6),
                             layout="constrained")
    for row, (title, cases) in enumerate(panels.items()):
        noises = sorted({_noise(ev) for ev in cases})
        for col, method in enumerate(methods):
            ax = axes[row, col]
            mine = {_noise(ev): ev for ev in cases if _method(ev) == method}
            bottom = np.zeros(len(noises))
            for level in fq.SHARES:
                f = np.array([(mine[n]["level_fractions"] or {}).get(level, 0.0) if n in mine
                              else 0.0 for n in noises])
                ax.bar(range(len(noises)), f, bottom=bottom, color=_LEVEL_COLOURS[level],
                       label=_SHARE_LABELS.get(level, f"Level {level}"))
                bottom += f
            truth = cases[0]["truth"]["level"]
            ax.set_title(f"{title}\n{method} (truth LOES: Level {truth})", fontsize=8)
            ax.set_xticks(range(len(noises)), [f"{n:.0%}" for n in noises], fontsize=7)
            ax.set_ylim(0, 1.0)
            ax.set_xlabel("output noise level")
            if col == 0:
                ax.set_ylabel("fraction of all runs")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, loc="outside lower center", ncol=5)
    fig.suptitle("Level of the identified LOES (MIL-F-8785C Table IV, Figures 1-3, 3.5.3), "
                 "fraction of runs")
    return save_figure(fig, out_dir, "fq_levels")


def write_fq_plots(store, out_dir, evaluation: list[dict] | None = None) -> list[Path]:
    """Write all four plots into ``out_dir``, in parallel where there are CPUs for it
    (:func:`bench.report.plotting.render_parallel`, each process reading the store itself);
    returns the paths (PNG, then SVG on request, per plot, in order)."""
    evaluation = evaluation if evaluation is not None else fq.evaluate_study(store)
    plots = (cap_zeta_plot, tau_plot, bode_envelope_plot, level_fraction_plot)
    done = render_parallel((_plot_from, (plot, store.path, out_dir, evaluation))
                           for plot in plots)
    return [p for paths in done for p in paths]


def _plot_from(plot, store_path, out_dir, evaluation):
    from bench.study.store import Store

    with Store.open_existing(store_path) as store:
        return plot(store, out_dir, evaluation)

