"""The report of one identification of a recorded manoeuvre (``loes-bench identify --report``).

Before a LOES from flight data is believed, a flight-test engineer looks at three things besides
the numbers and their error bars, and this report shows each:

- **the time-domain fit**: the LOES driven by the measured input against the measured output,
  the residual, and ``fit = 1 - |y - y_loes| / |y - mean(y)|`` (100 % is a perfect match);
- **the frequency-domain fit**: the record's own response ``Y(w) / U(w)`` (the identifier's
  transforms on its grid) against the LOES, with the MIL-STD-1797A mismatch ``J`` (Appendix A,
  4.2.1.2: ``J = 20/n sum[(dG)^2 + 0.01745 (dphi)^2]``, see :mod:`bench.score.verdict`) over up to
  30 grid points nearest to log-spaced frequencies where the input carries energy, and whether the
  ratio stays inside the envelopes of maximum unnoticeable added dynamics. The measured response
  carries the record's noise: it adds to ``J`` on average (a perfect LOES on a noisy record has
  ``J > 0``) and can put single points outside the envelopes, so both read as an upper estimate;
- **the excitation**: frequencies of the band where the input's spectrum is more than 26 dB
  (a factor 20) below its peak are marked as poorly excited and left out of ``J``.

And, given a flight-phase category, the MIL-STD-1797A levels of the identified LOES
(:func:`bench.score.verdict.verdict`).

The LOES output for the time-domain fit is simulated from rest: exactly with the hold for a held
input (``hold = "zoh"``); for samples of a continuous input (``"none"``) as the response to the
input interpolated linearly between samples (``scipy.signal.lsim``), delayed by ``tau`` with a
cubic spline through the undelayed response. Where the identifier modelled a record that does not
start or end at rest (end terms ``p1 s + p0 - e^{-sT} (q1 s + q0)`` over the LOES denominator,
:mod:`bench.identify.czt_eem_oem`), the free response ``(p1 s + p0) / (s^2 + a1 s + a0)`` from the
initial state is added in time, and both end terms are taken out of the measured ``Y`` before
``Y / U``. A LOES that did not converge or is not stable (``a1 < 0`` or ``a0 <= 0``) gets no fit:
its simulation means nothing.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from bench import loes
from bench.identify.base import record_transforms, uniform_grid
from bench.identify.czt_eem_oem import end_columns
from bench.jsonio import dumps, write_text_atomic
from bench.plants.tf import TfPlant
from bench.record import Record
from bench.report.blocks import (
    Block,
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
from bench.report.labels import QUANTITIES, bandwidth_text, dropback_text
from bench.report.plotting import FORMATS, figure_formats, pyplot, save_figure
from bench.score.fq import LEVELS, mismatch

__all__ = ["loes_output", "fit_quality", "usable", "assess", "objective_text", "std_error_text",
           "other_std_error", "write_identify_report", "pitch_criteria_lines", "report_blocks",
           "provenance_lines", "level_lines", "level_probabilities_table", "LEVEL_4",
           "POOR_EXCITATION_RATIO", "J_POINTS"]

# Input spectrum more than this factor below its in-band peak: "poorly excited" (26 dB)
POOR_EXCITATION_RATIO = 0.05
# Frequencies for J: MIL-STD-1797A Appendix A 4.2.1.2 fits over "typically 20 to 30"
# log-spaced points in 0.1-10 rad/s
J_POINTS = 30


def loes_output(theta, record: Record, end_values=None) -> np.ndarray:
    """The LOES ``theta``'s response to the record's input (module docstring): from rest, plus
    the free response of the initial state where ``end_values`` ``[p1, p0, q1, q0]`` are given."""
    import scipy.interpolate
    import scipy.signal

    b1, b0, a1, a0, tau = (float(x) for x in theta[:5])
    t, u = record.time_s - record.time_s[0], np.asarray(record.inputs, dtype=float)
    if record.hold == "zoh":
        y = TfPlant(num=[b1, b0], den=[1.0, a1, a0], delay_s=tau).simulate(t, u).outputs
    else:
        _, y0, _ = scipy.signal.lsim(([b1, b0], [1.0, a1, a0]), u, t, interp=True)
        shifted = t - tau
        y = scipy.interpolate.CubicSpline(t, y0)(np.clip(shifted, 0.0, None))
        y = np.where(shifted < 0.0, 0.0, y)
    if end_values is not None:
        p1, p0 = (float(x) for x in end_values[:2])
        _, free = scipy.signal.impulse(([p1, p0], [1.0, a1, a0]), T=t)
        y = y + free
    return y


def usable(doc: dict) -> str | None:
    """Why the identified LOES of ``doc`` cannot be simulated for a fit, or None."""
    est = doc["estimate"]
    if any(est.get(k) is None for k in loes.PARAMS):
        return f"no finite estimate ({doc['reason']})"
    if not doc["converged"]:
        return f"the fit did not converge ({doc['reason']})"
    if not loes.is_stable([est[k] for k in loes.PARAMS]):
        return f"the LOES is not stable (a1 = {est['a1']:.4g}, a0 = {est['a0']:.4g})"
    return None


def objective_text(doc: dict) -> str:
    """The identifier's ``cost``, named as what it is: its own objective, not the report's J."""
    what = doc.get("cost_definition") or "its own definition"
    grid = " on the record's FFT bins" if doc["method"] == "fft-ls" else ""
    return (f"objective (the identifier's `cost`: {what}{grid}) {doc['cost']:.6g}; the fit "
            "quality is the J of the Fit section")


def std_error_text(doc: dict) -> str:
    """Which covariance ``std_error`` is (``extra["covariance"]``), and that the other is beside."""
    kind = doc.get("covariance")
    if kind is None:
        return "standard errors as the identifier reports them (its module docstring says how)"
    if not other_std_error(doc):
        return f"standard errors: {kind} (the identifier's `covariance` setting)"
    other = "white-noise" if kind.startswith("coloured") else "coloured-noise"
    return (f"standard errors: {kind} (the identifier's `covariance` setting); the {other} "
            "figure beside")


def other_std_error(doc: dict) -> dict:
    """The standard errors of the covariance not reported as ``std_error`` ({} if none)."""
    kind = doc.get("covariance")
    if kind is None:
        return {}
    return doc.get("std_error_white" if kind.startswith("coloured") else "std_error_coloured",
                   {}) or {}


def _log_picks(omega, n):
    """Indices of up to ``n`` grid points nearest to log-spaced frequencies over the grid."""
    targets = np.geomspace(omega[0], omega[-1], n)
    return np.unique(np.abs(omega[None, :] - targets[:, None]).argmin(axis=1))


def fit_quality(theta, record: Record, band_rad_s, points: int, end_values=None) -> dict:
    """Time- and frequency-domain fit of the LOES ``theta`` to ``record`` (module docstring);
    ``end_values``: the identifier's end terms ``[p1, p0, q1, q0]``, if it used them."""
    y = np.asarray(record.outputs, dtype=float)
    y_loes = loes_output(theta, record, end_values)
    resid = y - y_loes
    spread = float(np.linalg.norm(y - y.mean()))
    omega = uniform_grid(band_rad_s, points)
    u_tr, y_tr = record_transforms(record, omega)
    if end_values is not None:
        s = 1j * omega
        y_tr = y_tr - (end_columns(s, record.duration_s) @ np.asarray(end_values, float)) / (
            s * s + theta[2] * s + theta[3])
    excited = np.abs(u_tr) >= POOR_EXCITATION_RATIO * np.abs(u_tr).max()
    picks = _log_picks(omega, J_POINTS)
    picks = picks[excited[picks]]
    measured = y_tr / u_tr
    out = {
        "time_fit_percent": 100.0 * (1.0 - float(np.linalg.norm(resid)) / spread)
        if spread > 0 else None,
        "residual_rms": float(np.sqrt(np.mean(resid**2))),
        "output_rms": float(np.sqrt(np.mean(y**2))),
        "poorly_excited_rad_s": [round(float(w), 3) for w in omega[~excited]],
        "j_points": int(len(picks)),
    }
    if len(picks) >= 2:
        m = mismatch(theta, omega[picks], measured[picks])
        out.update(mil_std_J_measured=m["cost_J"], within_envelopes=m["within_envelopes"],
                   fraction_within_envelopes=m["fraction_within"],
                   outside_envelopes_rad_s=m["outside_rad_s"])
    return out, {"omega": omega, "measured": measured, "excited": excited, "picks": picks,
                 "y_loes": y_loes}


def _ci(value, se):
    if value is None or se is None or not math.isfinite(se):
        return ""
    return f"{value - 1.96 * se:.4g} .. {value + 1.96 * se:.4g}"


def _grid_text(doc) -> str:
    data = doc["data"]
    band = f"{doc['band_rad_s'][0]:g}-{doc['band_rad_s'][1]:g} rad/s"
    if doc["method"] == "fft-ls":
        return f"over {band} on the record's FFT bins (the report's response: {data['points']} " \
               "uniform points)"
    return f"over {band} on {data['points']} uniform points"


def _source_lines(source: dict) -> list[str]:
    """Where the samples came from (``Record.provenance``): format, channels, rates, window."""
    if not source:
        return []
    lines = [f"Source: {source['format']} file; grid {source['rate_hz']:.6g} samples/s "
             f"({source['rate_rule']})."]
    for role, ch in source["channels"].items():
        extra = ""
        if ch.get("scale", 1.0) != 1.0:
            extra += f"; scaled by {ch['scale']:g}"
        if ch.get("unit"):
            extra += (f"; unit {ch['unit']} ({ch['unit_source']}) converted to "
                      f"{ch['converted_to']}")
        lines.append(f"{role.capitalize()} `{ch['name']}` (time `{ch['time']}`): "
                     f"{ch['samples']} samples at {ch['rate_hz']:.6g} samples/s, "
                     f"{ch['treatment']}{extra}.")
    w = source["window"]
    lines.append(f"Window: {w['t0_s']:.6g} to {w['t1_s']:.6g} s of the file's clock "
                 f"({w['rule']}; segment {w['segment']} of {w['segments']}).")
    return lines


def provenance_lines(doc: dict) -> list[str]:
    """The record's provenance in words, one line each (names in Markdown backticks): the file,
    its columns and samples, where every channel came from and how it was treated
    (``doc["data"]``, the JSON's ``data``), for the console, ``identify.md`` and
    ``identify.html`` alike."""
    data = doc["data"]
    cols = data["columns"]
    output = cols["output"] if isinstance(cols["output"], str) else ", ".join(cols["output"])
    time = f"`{cols['time']}`" if cols["time"] else "each channel its own"
    return [f"File `{data['file']}`: time {time}, input `{cols['input']}`, output `{output}`; "
            f"{data['samples']} samples at "
            f"{data['rate_hz']:.6g} samples/s, {data['duration_s']:.6g} s.",
            *_source_lines(data.get("source") or {}),
            f"Input hold: `{data['hold']}`; offsets removed: `{data['remove_offset']}`"
            + ("; the record does not start or end at rest: the identifier modelled its end "
               "transients (end terms)." if doc.get("end_terms") else ".")]


LEVEL_4 = ("Level 4 is worse than Level 3: outside every Level's boundary of the criterion "
           "(MIL-STD-1797A 4.2.1.2).")


def level_probabilities_table(v: dict) -> Table | None:
    """The Monte Carlo level probabilities of the verdict ``v`` (its ``level_uncertainty``,
    :mod:`bench.score.level_uncertainty`) as a table: one row per criterion and overall."""
    lu = v.get("level_uncertainty")
    if not lu:
        return None
    rows = [(c, f"Level {lu['at_estimate'][c]}",
             *(f"{probs.get(k, 0.0):.1%}" for k in LEVELS)) for c, probs in
            lu["probabilities"].items()]
    return Table(("criterion", "at the estimate", *(f"Level {k}" for k in LEVELS)), rows)


def level_lines(v: dict) -> list[str]:
    """The level probabilities of the verdict ``v`` in words, for the console."""
    lu = v.get("level_uncertainty")
    if not lu:
        return [LEVEL_4]
    from bench.score.level_uncertainty import format_lines

    return [*format_lines(lu), LEVEL_4]


def _with_code(text: str) -> tuple:
    """Running text from a line with Markdown backticks: the quoted parts as code spans."""
    parts = text.split("`")
    return spans(*(code(p) if i % 2 else p for i, p in enumerate(parts) if p))


def report_blocks(doc: dict) -> list[Block]:
    """``identify.md`` and ``identify.html`` as report blocks (:mod:`bench.report.blocks`)."""
    data, fit, est, se = doc["data"], doc["fit"], doc["estimate"], doc["std_error"]
    units = {k: q.unit for k, q in QUANTITIES.items() if q.unit}  # of the stored values
    out: list[Block] = [Heading(1, spans("LOES identification of ", code(data["file"]))),
                        Heading(2, "Record"),
                        Bullets(tuple(_with_code(ln) for ln in provenance_lines(doc))),
                        Heading(2, "Identifier"),
                        Bullets((f"{doc['method']} {_grid_text(doc)}; converged: "
                                 f"{doc['converged']} ({doc['reason']}), {doc['iterations']} "
                                 f"iterations; {objective_text(doc).replace('`', '')}.",)),
                        Heading(2, "Estimate"),
                        Paragraph(f"{std_error_text(doc).replace('`', '').capitalize()}; "
                                  "95 % interval = estimate +- 1.96 standard errors.")]
    other = other_std_error(doc)
    other_head = ("white" if doc["covariance"].startswith("coloured") else "coloured"
                  ) if other else ""
    header = ("parameter", "estimate", "standard error", "95 % interval",
              *((f"{other_head} standard error",) if other else ()))
    rows = []
    for key, value in est.items():
        s, o = se.get(key), other.get(key)
        name = f"{key} ({units[key]})" if key in units else key
        tail = (("" if o is None else f"{o:.3g}",) if other else ())
        rows.append((name, f"{value:.6g}", "" if s is None else f"{s:.3g}", _ci(value, s), *tail)
                    if value is not None else (name, "n/a", "", "", *(("",) if other else ())))
    out += [Table(header, tuple(rows)), Heading(2, "Fit")]
    lines = []
    if fit.get("skipped"):
        lines.append(f"No fit shown: {fit['skipped']}.")
    if fit.get("time_fit_percent") is not None:
        lines.append(f"Time domain: fit {fit['time_fit_percent']:.1f} % "
                     "(1 - |y - y_loes| / |y - mean y|); residual RMS "
                     f"{fit['residual_rms']:.4g} against output RMS {fit['output_rms']:.4g}.")
    if fit.get("mil_std_J_measured") is not None:
        env = ("inside the envelopes of maximum unnoticeable added dynamics at every point"
               if fit["within_envelopes"] else
               f"outside the envelopes at {', '.join(map(str, fit['outside_envelopes_rad_s']))}"
               " rad/s")
        lines.append(f"Frequency domain: MIL-STD-1797A J = {fit['mil_std_J_measured']:.3g} "
                     f"against the record's own response Y/U at {fit['j_points']} well-excited "
                     f"grid points nearest to log-spaced frequencies; measured / LOES {env}. "
                     "The measured response carries the record's noise, which adds to J on "
                     "average and can put single points outside the envelopes: read both as an "
                     "upper estimate of the LOES mismatch.")
    poor = fit.get("poorly_excited_rad_s") or []
    if "poorly_excited_rad_s" in fit:
        lines.append("Excitation: " + (
            f"{len(poor)} of {data['points']} grid points have an input spectrum more than "
            f"26 dB below its peak (between {poor[0]:g} and {poor[-1]:g} rad/s); they are left "
            "out of J." if poor else
            "the input spectrum stays within 26 dB of its peak over the whole band."))
    out.append(Bullets(tuple(lines)))
    v = doc.get("verdict")
    if v:
        out += [Heading(2, "Flying qualities (MIL-STD-1797A)"),
                Paragraph(spans(f"Category {v['category']}: ", strong(f"Level {v['level']}"),
                                " overall (" + ", ".join(f"{k} Level {lv}" for k, lv in
                                                        v["criteria"].items())
                                + f"); n/alpha {v['inputs']['n_alpha_g_per_rad']:.4g} g/rad ("
                                + doc.get("n_alpha_source", "given") + "). Criteria and their "
                                "sources: ", code("bench/score/boundaries.py"),
                                ", docs/criteria.md."))]
        out += [Bullets(tuple([*(v.get("conflicts") or []),
                               *(f"Boundary case: {c}" for c in v.get("boundary_cases") or []),
                               *(f"{name} Level {r['level']}: {r['source']}"
                                 + ("" if r.get("margin") is None else
                                    f", margin {r['margin']:+.3g} {r['margin_unit']} in "
                                    f"{r['margin_input']}")
                                 for name, r in (v.get("levels") or {}).items())]))]
        table = level_probabilities_table(v)
        if table is not None:
            lu = v["level_uncertainty"]
            out += [Paragraph(f"Level probabilities ({lu['method']}):"), table,
                    *([Bullets(tuple(lu["warnings"]))] if lu.get("warnings") else [])]
        out.append(Paragraph(LEVEL_4))
    criteria = pitch_criteria_lines(doc.get("pitch_criteria"))
    if criteria:
        out += [Heading(2, criteria[0].removeprefix("## ")),
                Bullets(tuple(ln.removeprefix("- ").replace("`", "") for ln in criteria[2:]))]
    out += [Heading(2, "Plots"),
            Image("identify_time.png", "input, output" + (
                ", LOES, residual" if fit.get("time_fit_percent") is not None else "")),
            Image("identify_bode.png", "measured response" + (
                " and LOES" if not fit.get("skipped") else ""))]
    return out


def _html(doc: dict, blocks: list[Block], png_paths) -> str:
    """``identify.html``: the report's blocks rendered as a page, every plot embedded (base64
    PNG ``data:`` URIs, so the file stands alone)."""
    import base64

    import jinja2

    env = jinja2.Environment(loader=jinja2.PackageLoader("bench.report", "templates"),
                             autoescape=True, keep_trailing_newline=True)
    figures = {p.name: {"src": "data:image/png;base64,"
                               + base64.b64encode(p.read_bytes()).decode("ascii"),
                        "alt": p.stem, "caption": p.name} for p in png_paths}
    title = blocks[0]
    return env.get_template("identify.html.j2").render(
        title="".join(s.text for s in title.text), warnings=doc.get("warnings", []),
        blocks=blocks[1:], figures_by_src=figures)


def _axis_label(doc: dict, role: str) -> str:
    """``NAME (UNIT)`` of the record's ``role`` channel as the identifier saw it: the unit it was
    converted to (``--output-unit``, an HDF5 ``units`` attribute), else the file's own, which
    the file does not name."""
    name = doc["data"]["columns"][role]
    name = name if isinstance(name, str) else name[0]
    ch = ((doc["data"].get("source") or {}).get("channels") or {}).get(role) or {}
    unit = ch.get("converted_to") if ch.get("unit") else None
    if unit is None:
        unit = "the file's unit" + (f" x {ch['scale']:g}" if ch.get("scale", 1.0) != 1.0 else "")
    return f"{name} ({unit})"


def _plots(record, doc, curves, out_dir) -> list[Path]:
    plt = pyplot()
    t = record.time_s
    y_loes = curves.get("y_loes")
    fig, axes = plt.subplots(3 if y_loes is not None else 2, 1, figsize=(8, 7), sharex=True)
    in_label, out_label = (_axis_label(doc, role) for role in ("input", "output"))
    axes[0].plot(t, record.inputs, lw=1)
    axes[0].set_ylabel(in_label)
    axes[1].plot(t, record.outputs, lw=1, label="measured")
    if y_loes is not None:
        axes[1].plot(t, y_loes, lw=1.2, label="LOES")
        axes[2].plot(t, record.outputs - y_loes, lw=0.8, color="0.3")
        axes[2].set_ylabel("residual " + out_label[out_label.rindex("("):])
    axes[1].set_ylabel(out_label)
    axes[1].legend(fontsize=8)
    axes[-1].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    fit = doc["fit"].get("time_fit_percent")
    fig.suptitle(f"{Path(doc['data']['file']).name}: {doc['method']}"
                 + (f", fit {fit:.1f} %" if fit is not None else ", no fit"), fontsize=10)
    with figure_formats(FORMATS):  # two small figures: both formats cost nothing here
        paths = save_figure(fig, out_dir, "identify_time", tight=True)

    from matplotlib.ticker import NullFormatter

    omega, h, excited, picks = (curves[k] for k in ("omega", "measured", "excited", "picks"))
    fig, (ax_g, ax_p) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    phase = np.degrees(np.unwrap(np.angle(h)))
    for mask, style, colour, label in ((excited, "o", "C0", "measured Y/U"),
                                       (~excited, "x", "0.6", "poorly excited")):
        ax_g.semilogx(omega[mask], 20 * np.log10(np.abs(h[mask])), style, ms=2.5, color=colour,
                      label=label)
        ax_p.semilogx(omega[mask], phase[mask], style, ms=2.5, color=colour)
    if not doc["fit"].get("skipped"):
        theta = np.array([doc["estimate"][k] for k in loes.PARAMS])
        g = loes.response(theta, omega)
        ax_g.semilogx(omega[picks], 20 * np.log10(np.abs(h[picks])), "s", ms=4, mfc="none",
                      color="C2", label="points of J")
        ax_g.semilogx(omega, 20 * np.log10(np.abs(g)), "-", color="C1", label="LOES")
        ax_p.semilogx(omega, np.degrees(np.unwrap(np.angle(g))), "-", color="C1")
    ax_g.set_ylabel("gain (dB)")
    ax_p.set_ylabel("phase (deg)")
    ax_p.set_xlabel("frequency (rad/s)")
    ax_g.legend(fontsize=8)
    for ax in (ax_g, ax_p):
        ax.grid(alpha=0.3, which="both")
        ax.xaxis.set_minor_formatter(NullFormatter())
    j = doc["fit"].get("mil_std_J_measured")
    fig.suptitle(f"{Path(doc['data']['file']).name}: measured response"
                 + (f" and LOES, J = {j:.3g}" if j is not None else ""), fontsize=10)
    with figure_formats(FORMATS):
        return paths + save_figure(fig, out_dir, "identify_bode", tight=True)


def pitch_criteria_lines(criteria: dict | None) -> list[str]:
    """The report's section on the LOES-free cross-checks (:func:`_pitch_criteria`)."""
    if not criteria:
        return []
    return ["## Bandwidth and dropback (beside the LOES verdict)", "",
            "- Pitch-attitude bandwidth (MIL-STD-1797A 4.2.1.2; no Level: its boundaries were "
            "not found in a checkable form), from the record's own Y/U at its well-excited "
            "grid points (noise included): "
            f"{bandwidth_text(criteria.get('record_bandwidth'))}.",
            f"- The same from the identified LOES: "
            f"{bandwidth_text(criteria.get('loes_bandwidth'))}.",
            "- Gibson's dropback of the identified LOES after a step held to steady pitch "
            f"rate: {dropback_text(criteria.get('loes_dropback'))}.",
            "- Definitions and sources: `bench/score/bandwidth.py`."]


def write_identify_report(record: Record, doc: dict, out_dir) -> tuple[dict, list[Path]]:
    """Add ``fit`` to the identify document ``doc`` and write ``identify.md``,
    ``identify.html`` (plots embedded), ``identify.json`` and the plots into ``out_dir``;
    returns the document and the paths.

    Every file is made in a scratch folder beside ``out_dir`` and moved into place when all are
    made, ``identify.md`` last: a failure leaves no half-written report (OSError is raised).
    """
    out_dir = Path(out_dir)
    doc, curves = assess(record, doc)
    out_dir.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix=".identify-", dir=out_dir))
    try:
        made = _plots(record, doc, curves, scratch)
        blocks = report_blocks(doc)
        markdown = to_markdown(blocks)
        write_text_atomic(scratch / "identify.json", dumps(doc))
        write_text_atomic(scratch / "identify.html",
                          _html(doc, blocks, [p for p in made if p.suffix == ".png"]))
        write_text_atomic(scratch / "identify.md", markdown)
        paths = []
        for name in [p.name for p in made] + ["identify.json", "identify.html", "identify.md"]:
            os.replace(scratch / name, out_dir / name)
            paths.append(out_dir / name)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return doc, [paths[-1], paths[-2], paths[-3], *paths[:-3]]


def assess(record: Record, doc: dict) -> tuple[dict, dict]:
    """``doc`` with its ``fit`` (:func:`fit_quality`, or why there is none) and the curves of
    the plots."""
    why_not = usable(doc)
    if why_not is None:
        theta = np.array([doc["estimate"][k] for k in loes.PARAMS], dtype=float)
        fit, curves = fit_quality(theta, record, tuple(doc["band_rad_s"]),
                                  doc["data"]["points"], doc.get("end_term_values"))
        if not np.all(np.isfinite(curves["y_loes"])):
            fit = {k: v for k, v in fit.items() if k not in ("time_fit_percent",
                                                               "residual_rms")}
            curves["y_loes"] = None
    else:
        omega = uniform_grid(tuple(doc["band_rad_s"]), doc["data"]["points"])
        u_tr, y_tr = record_transforms(record, omega)
        excited = np.abs(u_tr) >= POOR_EXCITATION_RATIO * np.abs(u_tr).max()
        fit = {"skipped": why_not}
        curves = {"omega": omega, "measured": y_tr / u_tr, "excited": excited,
                  "picks": np.array([], dtype=int), "y_loes": None}
    doc = {**doc, "fit": fit}
    doc["pitch_criteria"] = _pitch_criteria(doc, curves, why_not)
    return doc, curves


def _pitch_criteria(doc: dict, curves: dict, why_not: str | None) -> dict:
    """The LOES-free cross-checks (:mod:`bench.score.bandwidth`): bandwidth / phase delay of the
    record's own Y/U at its well-excited grid points and, with a usable estimate, bandwidth and
    dropback of the identified LOES."""
    from bench.score import bandwidth

    if why_not is None:
        out = bandwidth.pitch_criteria([doc["estimate"][k] for k in loes.PARAMS],
                                       band_rad_s=doc["band_rad_s"],
                                       category=(doc.get("verdict") or {}).get("category"))
    else:
        out = {"loes_bandwidth": {"reason": why_not}, "loes_dropback": {"reason": why_not}}
    excited = curves["excited"]
    if int(excited.sum()) >= 2:
        out["record_bandwidth"] = bandwidth.pitch_bandwidth(curves["omega"][excited],
                                                            curves["measured"][excited])
    else:
        out["record_bandwidth"] = {"reason": "fewer than two well-excited grid points"}
    return out
