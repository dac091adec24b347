"""One self-contained HTML report per study: ``report.html``, built from the study's store alone.

Title, conditions (scenario, seeds, provenance, flight condition), the per-case table, the
flying-qualities table (fraction of runs at each MIL-STD-1797A 4.2.1.2 Level per noise level and
method, with the truth LOES's Level beside), the study's report blocks (:mod:`bench.report.blocks`,
the same as its Markdown report), and every plot embedded as a base64 PNG ``<img>`` with alt
text. Rendered from that data by the Jinja2 template ``templates/report.html.j2`` with
autoescaping on. Plain HTML with one inline ``<style>``: no script, no external resource (no CDN,
no remote font, no linked image), so the file can be mailed, archived or opened offline as it is.
"""

from __future__ import annotations

import base64
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path

import jinja2

from bench import forms
from bench.report import fq_plots
from bench.report.blocks import Block, Heading, Image, Paragraph, Table, code, spans, strong
from bench.report.labels import (
    QUANTITIES,
    bandwidth_text,
    case_name,
    case_words,
    dropback_text,
    natural_key,
)
from bench.score import fq
from bench.score.n_alpha import AIRSPEED_CAVEAT
from bench.study.results import result_document

__all__ = ["write_html", "level_blocks", "HTML_NAME", "TEMPLATE_NAME", "KEY_FIGURES"]

HTML_NAME = "report.html"
TEMPLATE_NAME = "report.html.j2"

# The chart the page opens with: the first of these in out_dir (std and RMSE against noise per
# method where the study compares methods, the Level fractions otherwise).
KEY_FIGURES = ("league.png", "fq_levels.png")

# The report's own plots (bench.report.tables), embedded when present in out_dir.
_REPORT_PLOTS = {
    "time_histories.png": "Time histories of each excitation: input and measured pitch rate, "
    "clean and with the highest noise level (run 0).",
    "bode.png": "Bode plot of the high-order plant, the truth LOES and the identified LOES.",
    "league.png": "Std (solid) and RMSE against the truth (dashed) of zeta, omega and tau "
    "against noise level, one colour per method, one row per plant and input.",
}
_FQ_ALT = {
    "fq_cap_zeta.png": "CAP against short-period damping ratio, with the MIL-STD-1797A "
    "Level 1, 2 and 3 boxes of the flight-phase category; one point per run, colour per "
    "method, the truth LOES as a star.",
    "fq_tau.png": "Equivalent time delay of every run per noise level and method against the "
    "Level 1, 2 and 3 limits of 0.10, 0.20 and 0.25 s.",
    "fq_bode_envelopes.png": "Bode plot of plant, truth LOES and identified median LOES with "
    "the MIL-STD-1797A allowable-mismatch envelopes around the truth LOES, and the mismatch of "
    "each LOES against the envelopes.",
    "fq_levels.png": "Stacked bars: fraction of runs at each MIL-STD-1797A Level per noise "
    "level, one panel per input and method.",
}


@lru_cache(maxsize=1)
def _template() -> jinja2.Template:
    env = jinja2.Environment(loader=jinja2.PackageLoader("bench.report", "templates"),
                             autoescape=True, undefined=jinja2.StrictUndefined,
                             trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True)
    return env.get_template(TEMPLATE_NAME)


def write_html(store, out_dir, doc: dict | None = None, summary: Sequence[Block] | None = None,
               evaluation: list[dict] | None = None, plots=None,
               lead: Sequence[tuple] | None = None,
               ranking: Sequence[Block] | None = None) -> Path:
    """Write the study's self-contained ``report.html`` into ``out_dir``.

    Parameters
    ----------
    store : bench.study.store.Store
        The study's open store.
    out_dir : path-like
        Where ``report.html`` (and the flying-qualities plots, PNG + SVG) are written.
    doc : dict, optional
        ``bench.study.results.result_document(store)``, computed when not given.
    summary : sequence of bench.report.blocks blocks, optional
        The study's report blocks (``bench.report.tables.report_blocks``), shown after the
        tables without their title; image blocks are embedded when the PNG is in ``out_dir``,
        their alt text is shown otherwise. No summary section without it.
    evaluation : list of dict, optional
        ``bench.score.fq.evaluate_study(store)``, computed when not given.
    plots : list of path-like, optional
        PNG files to embed. By default the four flying-qualities plots of
        :mod:`bench.report.fq_plots` (written now) and the report's ``time_histories.png`` and
        ``bode.png`` where present in ``out_dir``. A plot the summary already shows is not
        repeated.
    lead : sequence of running text (:func:`bench.report.blocks.spans`), optional
        The verdict the page opens with (the paper's claims, the league's headline), before the
        MIL-STD-1797A Levels of the truth and of the identified LOES; beside it the key chart,
        the first of :data:`KEY_FIGURES` in ``out_dir``.
    ranking : sequence of bench.report.blocks blocks, optional
        The league's ranking (:func:`bench.report.league.ranking_blocks`), right after the
        verdict, before the details.

    Returns
    -------
    pathlib.Path
        The path of ``report.html``.
    """
    if isinstance(summary, str):
        raise TypeError("write_html: summary takes report blocks "
                        "(bench.report.tables.report_blocks), not Markdown text")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    doc = doc if doc is not None else result_document(store)
    evaluation = evaluation if evaluation is not None else fq.evaluate_study(store)
    if plots is None:
        written = fq_plots.write_fq_plots(store, out_dir, evaluation)
        plots = [out_dir / name for name in _REPORT_PLOTS if (out_dir / name).exists()]
        plots += [p for p in written if p.suffix == ".png"]
    meta = store.meta()
    title = (meta.get("report") or {}).get("title") or doc.get("scenario") or "loes-bench study"
    summary = list(summary or [])
    if summary and isinstance(summary[0], Heading) and summary[0].level == 1:
        summary = summary[1:]  # the page has its own title
    key = next((out_dir / n for n in KEY_FIGURES if (out_dir / n).is_file()), None)
    figures_by_src = _summary_figures(summary, out_dir, exclude=key)
    shown = {Path(f["path"]).name for f in figures_by_src.values()}
    if key is not None:
        shown.add(key.name)
    judged = any(not ev.get("skipped") for ev in evaluation)
    page = _template().render(
        # the answer first (the league's verdict and ranking), then the flying-qualities lines
        title=title, lead=list(lead or []), ranking=list(ranking or []),
        fq_lead=_fq_verdict(evaluation),
        key_figure=None if key is None else _figure(key),
        key_src=None if key is None else key.name,
        conditions=_conditions(doc, meta, evaluation),
        cases=_case_table(doc, evaluation),
        # the LOES-free cross-checks: details of the flying-qualities section, not the verdict
        fq_notes=[*_fq_notes(evaluation),
                  *("".join(s.text for s in item) for item in _pitch_lead(evaluation))],
        levels=_level_table(evaluation), no_levels=_no_levels_text(evaluation),
        summary=summary, figures_by_src=figures_by_src,
        figures=[_figure(Path(p), None if judged or Path(p).name not in _FQ_ALT else
                         f"{Path(p).stem}: empty, {_NO_VERDICT}")
                 for p in plots if Path(p).name not in shown])
    path = out_dir / HTML_NAME
    path.write_text(page, encoding="utf-8")
    return path


# --- the page's data ------------------------------------------------------------------------
# Tables go to the template as {"head": [str], "rows": [[(text, css class)]], "text_cols": n}.

def _num(x, spec: str) -> str:
    return "n/a" if x is None else format(x, spec)


def _conditions(doc: dict, meta: dict, evaluation: list[dict]) -> list[tuple]:
    """The Conditions list, one item of running text (:func:`bench.report.blocks.spans`) each."""
    prov = doc.get("provenance") or {}
    packages = ", ".join(f"{k} {v}" for k, v in (prov.get("packages") or {}).items() if v)
    items = [spans("Scenario ", code(doc.get("scenario")), " (digest ",
                   code(doc.get("scenario_digest")), f"), base seed {doc.get('seed')}, "
                   f"{doc.get('seeds')} Monte Carlo runs per case.")]
    if meta.get("description"):
        items.append(spans(meta["description"]))
    items.append(spans("Noise: white Gaussian on the measured output, std = level x RMS of the "
                       "clean output. Statistics over converged runs only; ± is the Monte Carlo "
                       "standard deviation."))
    dirty = (" with uncommitted changes to bench/, models/ or scenarios/"
             if prov.get("uncommitted_changes") else "")
    items.append(spans("Made by commit ", code(prov.get("commit")),
                       f"{dirty}, Python {prov.get('python')}, {packages}."))
    conditions = {}
    for ev in evaluation:
        fc = ev.get("flight_condition")
        text = (_flight_condition_text(fc) if isinstance(fc, dict)
                else f"none ({ev['skipped']})")
        conditions.setdefault(text, []).append(ev["case_index"])
    for text, cases in conditions.items():
        scope = "all cases" if len(conditions) == 1 else f"cases {cases}"
        items.append(spans(f"Flight condition ({scope}): {text}"))
    return items


def _flight_condition_text(fc: dict) -> str:
    category = fc.get("category")
    cls = fc.get("class", fc.get("aircraft_class"))
    parts = [fc.get("description") or "",
             f"Category {category}" if category else "no category (no verdict)",
             f"Class {cls}" if cls else ""]
    if fc.get("airspeed_m_s") is not None:
        parts.append(f"airspeed {fc['airspeed_m_s']:g} m/s")
    if fc.get("n_alpha_g_per_rad") is not None:
        source, detail = fc.get("n_alpha_source"), fc.get("n_alpha_detail")
        said = (f"{source}: {detail}" if source and detail else source or detail
                or "given in [plant.flight_condition]")
        parts.append(f"n/alpha {fc['n_alpha_g_per_rad']:.4g} g/rad ({said})")
    else:
        parts.append(f"n/alpha = {AIRSPEED_CAVEAT}, per LOES")
    return ", ".join(p for p in parts if p)


def _mean_std(stat: dict, scale: float = 1.0, spec: str = ".3f") -> str:
    if not stat or stat.get("mean") is None:
        return "n/a"
    if stat.get("n", 2) < 2:  # one run has no scatter to show
        return f"{stat['mean'] * scale:{spec}} ± n/a"
    return f"{stat['mean'] * scale:{spec}} ± {stat['std'] * scale:{spec}}"


def _level_cell(level) -> tuple[str, str]:
    return ("n/a", "") if level is None else (f"{level}", f"l{level}")


def _study_keys(doc: dict, field: str) -> list[str]:
    """The scored (``field = "scored_names"``) or headline quantities of every form in the
    study, in order of first appearance."""
    return list(dict.fromkeys(k for c in doc["cases"]
                              for k in getattr(forms.of(c["truth"]), field)))


def _case_table(doc: dict, evaluation: list[dict]) -> dict:
    by_index = {ev["case_index"]: ev for ev in evaluation}
    keys, head_keys = _study_keys(doc, "scored_names"), _study_keys(doc, "headline_names")
    shown = [f"{QUANTITIES[k].short} ms" if QUANTITIES[k].shown_unit == "ms"
             else QUANTITIES[k].short for k in head_keys]
    head = ["case", "runs (conv.)", f"truth {' / '.join(shown)} / J",
            *(QUANTITIES[k].label for k in keys), "J / truth J (median over runs)",
            "J of median LOES", "median LOES in envelopes", "truth Level", "median LOES Level",
            "plant bandwidth (MIL-STD-1797A 4.2.1.2)", "median LOES dropback (Gibson)"]
    rows, notes = [], []
    for i, c in enumerate(doc["cases"]):
        ev = by_index.get(i, {})
        t, st = c["truth"], c["stats"]
        fit = (ev.get("fit") or {}).get("median") or {}
        median = (ev.get("median") or {}).get("verdict") or {}
        truth = " / ".join(f"{t[k] * QUANTITIES[k].scale:.{QUANTITIES[k].digits}f}"
                           if t.get(k) is not None else "n/a" for k in head_keys)
        rows.append([
            (case_name(c), "text"), (f"{c['runs']} ({c['converged']})", ""),
            (f"{truth} / {t['cost']:.2f}", ""),
            *((_mean_std(st.get(k), QUANTITIES[k].scale, f".{QUANTITIES[k].digits}f"), "")
              for k in keys),
            (_num(c.get("fit_cost_ratio_median"), ".2f"), ""),
            (_num(fit.get("cost_J"), ".2f"), ""),
            (_yes_no(fit.get("within_envelopes")), ""),
            _level_cell((ev.get("truth") or {}).get("level")),
            _level_cell(median.get("level")),
            *(_short_cell(text, notes) for text in _pitch_cells(ev.get("pitch_criteria"))),
        ])
    return {"head": head, "rows": rows, "text_cols": 1,
            "notes": [f"[{k}] {text}" for k, text in enumerate(notes, start=1)]}


def _short_cell(cell: tuple[str, str], notes: list[str]) -> tuple[str, str]:
    """A table cell kept short: a long sentence's reading (after its first ": ") goes to the
    table's numbered notes (each once), the cell keeps its figures and the note's number."""
    text, css = cell
    head, sep, tail = text.partition(": ")
    if not sep or len(text) <= 60:
        return cell
    if tail not in notes:
        notes.append(tail)
    return (f"{head} [{notes.index(tail) + 1}]", css)


def _pitch_cells(criteria: dict | None) -> list[tuple[str, str]]:
    """The plant's bandwidth and the median LOES's dropback (bench.score.fq.pitch_criteria)."""
    if not criteria:
        return [("n/a (not evaluated)", "text")] * 2
    median = criteria.get("median") or {}
    return [(bandwidth_text(criteria.get("plant")), "text"),
            (dropback_text(median.get("loes_dropback")), "text")]


def _yes_no(flag) -> str:
    return "n/a" if flag is None else ("yes" if flag else "no")


def _fq_verdict(evaluation: list[dict]) -> list[tuple]:
    """The MIL-STD-1797A 4.2.1.2 Level of the truth LOES and how often the identified median
    LOES lands on it, over the judged cases."""
    judged = [ev for ev in evaluation if not ev.get("skipped")]
    if not judged:
        return []
    truth = {}
    for ev in judged:
        truth.setdefault(ev["truth"]["level"], []).append(ev)
    same = sum(((ev.get("median") or {}).get("verdict") or {}).get("level")
               == ev["truth"]["level"] for ev in judged)
    levels = "; ".join(f"Level {lv} in {len(evs)} of {len(judged)} judged cases"
                       for lv, evs in sorted(truth.items(), key=lambda kv: str(kv[0])))
    sources = "; ".join(dict.fromkeys(
        ev["truth"]["source"] for ev in judged if ev["truth"].get("source")))
    phases = "; ".join(dict.fromkeys(ev["phase"] for ev in judged if ev.get("phase")))
    return [*_verdict_first_lines(judged),
            spans(strong("Flying qualities (MIL-STD-1797A 4.2.1.2 with MIL-F-8785C's numbers)"),
                  f": truth LOES {levels} ({phases}; the Level's numbers from {sources}); the "
                  f"median identified LOES has the truth's Level in {same} of {len(judged)}.")]


def _verdict_first_lines(judged: list[dict]) -> list[tuple]:
    """What the verdict must say before its Level (bench.score.fq.verdict_lines): where the LOES
    verdict does not apply, the criteria that disagree, boundary cases, the truth's margins;
    once per distinct line, with the cases it holds for."""
    seen: dict[str, list[int]] = {}
    for ev in judged:
        for line in ev.get("verdict_lines") or []:
            seen.setdefault(line, []).append(ev["case_index"])
    order = {"Not applicable": 0, "Disagreement": 1, "Boundary case": 2, "Margin": 3}
    out = []
    for line, cases in sorted(seen.items(), key=lambda kv: order[_line_head(kv[0])]):
        where = "all judged cases" if len(cases) == len(judged) else (
            f"case{'s' if len(cases) > 1 else ''} {', '.join(map(str, cases))}")
        out.append(spans(strong(_line_head(line)), f" ({where}): {line}."))
    return out


def _line_head(line: str) -> str:
    if line.startswith("LOES verdict not applicable"):
        return "Not applicable"
    if line.startswith("boundary case"):
        return "Boundary case"
    return "Margin" if " margin " in line else "Disagreement"


def _pitch_lead(evaluation: list[dict]) -> list[tuple]:
    """Beside the Levels: the plant's bandwidth and the truth LOES's dropback, once per
    distinct value (bench.score.fq.pitch_criteria)."""
    seen = {}
    for ev in evaluation:
        pc = ev.get("pitch_criteria")
        if pc:
            text = (f"plant pitch-attitude bandwidth {bandwidth_text(pc.get('plant'))}; truth "
                    f"LOES dropback {dropback_text((pc.get('truth') or {}).get('loes_dropback'))}")
            where = case_words({k: v for k, v in (ev.get("params") or {}).items()
                                if k not in ("noise.level", "identify.method")})
            names = seen.setdefault(text, [])
            if where not in names:
                names.append(where)
    return [spans(strong("Beside the Levels (no Level of their own)"),
                  f" ({'all cases' if len(seen) == 1 else '; '.join(n or 'base' for n in names)}"
                  f"): {text}.") for text, names in seen.items()]


def _fq_notes(evaluation: list[dict]) -> list[str]:
    skipped = [f"case {ev['case_index']}: {ev['skipped']}" for ev in evaluation
               if ev.get("skipped")]
    notes = ["Level per run of the identified LOES under the short-term pitch criteria of "
             "MIL-STD-1797A 4.2.1.2 with the numbers of MIL-F-8785C (5 November 1980): damping "
             "(3.2.2.1.2, Table IV), CAP with the omega_sp and n/alpha floors (3.2.2.1.1, "
             "Figures 1-3; the floors are readings of drawn lines, with the reading uncertainty "
             "stated in the margins) and equivalent time delay (0.10 / 0.20 / 0.25 s, 3.5.3, "
             "Table XIV); omega_sp T_theta2 (MIL-STD-1797A Appendix A, sources disagree) and "
             "user-supplied boundaries are reported beside the Level (docs/criteria.md). "
             "Level 4 is worse than Level 3; an "
             "unstable or non-minimum-phase fit (zeta < 0, a0 <= 0, 1/T_theta2 <= 0) counts as "
             "Level 4. Fractions are over all runs: a run without a fit (not converged) is the "
             "separate 'no fit' share, so each row adds up to 100 %; the envelope check "
             "is the MIL-STD-1797A Appendix A allowable mismatch of plant / LOES over the "
             "truth's band. Beside the Levels, the LOES-free cross-checks "
             "(bench/score/bandwidth.py): the pitch-attitude bandwidth and phase delay of "
             "MIL-STD-1797A 4.2.1.2 from the plant's stored response on a grid reaching past 2 "
             "omega_180 (no Level unless a boundaries file with its own source is given: none "
             "was found in a checkable form), and Gibson's dropback DB/q_ss and q_peak/q_ss "
             "after a step held to steady pitch rate, against his satisfactory region for "
             "precision tracking (a region, not a Level; Category A only, elsewhere 'region not "
             "applicable')."]
    if skipped:
        notes.append("Not judged: " + "; ".join(skipped) + ".")
    return notes


def _level_table(evaluation: list[dict]) -> dict | None:
    """The Level fractions per judged case; None when no case could be judged."""
    judged = [ev for ev in evaluation if not ev.get("skipped")]
    if not judged:
        return None
    other = list(dict.fromkeys(k for ev in judged for k in ev["params"]
                               if k not in ("noise.level", "identify.method")))
    head = [*other, "noise", "method", "category", "truth Level", "judged / runs",
            "Level 1", "Level 2", "Level 3", "worse than 3", "no fit", "damping L1", "CAP L1",
            "tau L1", "runs in envelopes"]
    ordered = sorted(judged, key=lambda ev: (
        [natural_key(k, ev["params"].get(k)) for k in other],
        float(ev["params"].get("noise.level", 0.0)), str(ev["params"].get("identify.method"))))
    rows = []
    for ev in ordered:
        fractions = ev["level_fractions"] or {}
        crit = ev["criteria_fractions"]
        row = [(str(ev["params"].get(k, "")), "text") for k in other]
        row += [(f"{float(ev['params'].get('noise.level', 0.0)):.0%}", ""),
                (str(ev["params"].get("identify.method", "")), "text"),
                (str(ev["category"]), "text"), _level_cell(ev["truth"]["level"]),
                (f"{ev['judged']} / {ev['runs']}", "")]
        row += [(_pct(fractions.get(level)), f"l{level}" if fractions.get(level) else "")
                for level in fq.LEVELS]
        row.append((_pct(fractions.get(fq.NO_FIT)), ""))
        row += [(_pct((crit[c] or {}).get("1")), "") for c in fq.CRITERIA]
        row.append((_pct((ev.get("fit") or {}).get("runs_within_envelopes_fraction")), ""))
        rows.append(row)
    return {"head": head, "rows": rows, "text_cols": len(other)}


_NO_VERDICT = "no case has a flight-phase category, so none was judged (no MIL-STD-1797A Level)"


def _no_levels_text(evaluation: list[dict]) -> str:
    """Why no case has Levels, from the cases' own reasons (no category given, mostly)."""
    reasons = list(dict.fromkeys(ev["skipped"] for ev in evaluation if ev.get("skipped")))
    if not reasons:
        return "No case to judge."
    given = (": no flight-phase category was given" if all(
        not isinstance(ev.get("flight_condition"), dict)
        or ev["flight_condition"].get("category") is None for ev in evaluation) else "")
    return (f"No case could be judged{given}, so no case has a MIL-STD-1797A Level "
            f"({'; '.join(reasons)}).")


def level_blocks(evaluation: list[dict]) -> list[Block]:
    """The flying-qualities section as report blocks (for ``summary.md``): the verdict line,
    the Level fractions per judged case and the notes, the same as the HTML's."""
    out = [Heading(2, "Flying qualities (MIL-STD-1797A 4.2.1.2)")]
    table = _level_table(evaluation)
    if table is None:
        return [*out, Paragraph(_no_levels_text(evaluation))]
    out += [Paragraph(line) for line in _fq_verdict(evaluation)]
    out.append(Table(table["head"], [[cell[0] for cell in row] for row in table["rows"]]))
    return out + [Paragraph(note) for note in _fq_notes(evaluation)]


def _pct(x) -> str:
    return "n/a" if x is None else f"{x:.0%}"


def _alt(path: Path, fallback: str) -> str:
    return _FQ_ALT.get(path.name) or _REPORT_PLOTS.get(path.name) or fallback


def _summary_figures(summary, out_dir: Path, exclude: Path | None = None) -> dict[str, dict]:
    """Figures of the summary's image blocks whose PNG is in ``out_dir``, by block ``src``
    (``exclude``, the key chart shown at the top, left out)."""
    out = {}
    for block in summary:
        path = out_dir / Path(block.src).name if isinstance(block, Image) else None
        if (path is not None and path.suffix.lower() == ".png" and path.is_file()
                and path != exclude):
            out[block.src] = _figure(path, _alt(path, block.alt or f"plot {path.stem}"),
                                     block.alt or None)
    return out


def _figure(path: Path, alt: str | None = None, caption: str | None = None) -> dict:
    """The PNG at ``path`` as a figure for the template: a base64 ``data:`` URI (never linked),
    alt text and caption."""
    alt = alt or _alt(path, f"plot {path.stem}")
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return {"path": str(path), "src": f"data:image/png;base64,{data}", "alt": alt,
            "caption": caption or alt}
