"""The paired regression gate (bench/study/gate.py, bench/study/paired.py), issue 25.

Most tests simulate estimate arrays directly: a baseline's runs and a candidate identifier's runs
on the same noise draws, scored by the real :func:`bench.score.stats.case_stats` and compared by
the gate's :func:`bench.study.gate.assess`. One test runs ``check`` end to end on a small real
study with test identifiers registered as plugins.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from bench.score.stats import case_stats
from bench.study import gate, paired

QS = ("zeta", "omega_rad_s", "tau_s", "inv_t_theta2_rad_s")
TRUTH = {"zeta": 0.61, "omega_rad_s": 1.02, "tau_s": 0.047, "inv_t_theta2_rad_s": 0.51}
# per-quantity scatter of the F-14 3-2-1-1 baseline at 10 % noise (tests/baselines/f14_3211.json)
SD = {"zeta": 0.010, "omega_rad_s": 0.0069, "tau_s": 0.003, "inv_t_theta2_rad_s": 0.012}
SEEDS = 30
TRIALS = 100


def _case(dev: dict, seed: int, accepted=None, se=None) -> dict:
    """A one-case document: run k's estimate of q is TRUTH[q] + dev[q][k], its reported
    standard error se[q][k] (none reported without ``se``)."""
    n = len(next(iter(dev.values())))
    accepted = [True] * n if accepted is None else accepted
    runs = [{"run_index": k, "converged": accepted[k], "accepted": accepted[k],
             "refusal": None if accepted[k] else "on_bound",
             "estimate": {q: TRUTH[q] + float(dev[q][k]) for q in dev},
             "std_error": {q: None if se is None else float(se[q][k]) for q in dev}}
            for k in range(n)]
    truth = {q: TRUTH[q] for q in dev}
    st = {q: v for q, v in case_stats(runs, TRUTH).items() if q in dev}
    case = {"params": {"noise.level": 0.1}, "runs": n, "converged": sum(accepted),
            "stats": st, "record_key": "k", "per_run": gate.per_run_block(runs, list(dev)),
            "truth": truth}
    return {"schema_version": 1, "scenario": "toy", "scenario_digest": "d", "seed": seed,
            "seeds": n, "cases": [case]}


def _draw(rng, tails: str, size) -> np.ndarray:
    """Unit-variance deviations, normal or Student t with 3 degrees of freedom."""
    if tails == "normal":
        return rng.standard_normal(size)
    return rng.standard_t(3, size) / math.sqrt(3.0)


def _trial(trial: int, candidate, tails="normal", quantities=QS, se=False):
    """Baseline and candidate documents of one trial (its own base seed): the baseline's
    deviations SD[q] * d, the candidate's ``candidate(d, rng)`` times SD[q]; with ``se``,
    reported standard errors SD[q] (1 + 0.1 g), g correlated 0.9 between the two."""
    rng = np.random.default_rng(np.random.SeedSequence([25, trial]))
    d = {q: _draw(rng, tails, SEEDS) for q in quantities}
    c = {q: candidate(q, d[q], rng) for q in quantities}
    se_base = se_cand = None
    if se:
        g = {q: rng.standard_normal(SEEDS) for q in quantities}
        se_base = {q: SD[q] * (1 + 0.1 * g[q]) for q in quantities}
        se_cand = {q: SD[q] * (1 + 0.1 * (0.9 * g[q] + math.sqrt(0.19)
                                          * rng.standard_normal(SEEDS))) for q in quantities}
    base = _case({q: SD[q] * d[q] for q in quantities}, seed=trial, se=se_base)
    cand = _case({q: SD[q] * c[q] for q in quantities}, seed=trial, se=se_cand)
    return cand, base


def _flagged(cand, base) -> bool:
    return any(r["verdict"] == "worse" for r in gate.compare(cand, base))


def _binomial_limits(p: float, n: int = TRIALS, level: float = 0.99) -> tuple[int, int]:
    lo = int(stats.binom.ppf((1 - level) / 2, n, p))
    hi = int(stats.binom.isf((1 - level) / 2, n, p))
    return lo, hi


def test_identical_runs_are_same_at_once():
    cand, base = _trial(0, lambda q, d, rng: d)
    found = gate.assess(cand, base)
    assert {r["verdict"] for r in found["rows"]} == {"same"}
    assert {r["test"] for r in found["rows"]} == {"identical estimates", "identical acceptance"}
    assert found["figures"] == 0  # nothing with seed noise left to share alpha over


@pytest.mark.slow
def test_a_1_5x_scaling_of_every_deviation_is_worse_in_95_of_100():
    # correlation 1: each estimate's deviation from the truth scaled by 1.5
    hits = sum(_flagged(*_trial(t, lambda q, d, rng: 1.5 * d)) for t in range(TRIALS))
    assert hits >= 95, hits


@pytest.mark.slow
def test_independent_scatter_to_1_5x_is_flagged_as_often_as_the_gate_predicts():
    # tau only: its deviation plus independent scatter to 1.5x the std (correlation 1 / 1.5)
    def wider(q, d, rng):
        return d + math.sqrt(1.5**2 - 1) * rng.standard_normal(len(d)) if q == "tau_s" else d

    hits, predicted, rhos = 0, [], []
    for t in range(TRIALS):
        cand, base = _trial(t, wider)
        found = gate.assess(cand, base)
        hits += any(r["verdict"] == "worse" for r in found["rows"])
        tau = next(s for s in found["sensitivity"] if s["quantity"] == "tau_s")
        rhos.append(tau["correlation"])
        predicted.append(paired.std_ratio_power(1.5, SEEDS, SEEDS, tau["correlation"],
                                                tau["kurtosis"], gate.ALPHA / found["figures"]))
    assert 0.55 < np.mean(rhos) < 0.78  # about 1 / 1.5
    lo, hi = _binomial_limits(float(np.mean(predicted)))
    assert lo <= hits <= hi, (hits, np.mean(predicted), lo, hi)


@pytest.mark.slow
@pytest.mark.parametrize("tails", ["normal", "t3"])
def test_an_equivalent_identifier_is_flagged_in_at_most_3_of_100(tails):
    # the same std, run-by-run correlation 0.9, every quantity; false alarms of the whole gate
    def equivalent(q, d, rng):
        return 0.9 * d + math.sqrt(1 - 0.81) * _draw(rng, tails, len(d))

    hits = sum(_flagged(*_trial(t, equivalent, tails)) for t in range(TRIALS))
    assert hits <= 3, hits
    # with reported standard errors too (12 figures: |bias|, std, mean std error)
    hits = sum(_flagged(*_trial(t, equivalent, tails, se=True)) for t in range(TRIALS))
    assert hits <= 3, hits


def test_the_quoted_case_is_flagged_with_its_test_and_correlation():
    # issue 17: tau std 0.00573 against 0.003 at 30 seeds; the same draws at the run-by-run
    # correlation 0.90 the issue measured between czt-eem-oem and time-oe
    rng = np.random.default_rng(17)
    d, e = rng.standard_normal(SEEDS), rng.standard_normal(SEEDS)
    d = (d - d.mean()) / d.std(ddof=1)
    e = e - d * (e @ d) / (d @ d)
    e = (e - e.mean()) / e.std(ddof=1)
    y = 0.9 * d + math.sqrt(1 - 0.81) * e  # sample correlation 0.9 and sample std 1 exactly
    base = _case({"tau_s": 0.003 * d}, seed=1)
    cand = _case({"tau_s": 0.00573 * y}, seed=1)
    rows = gate.compare(cand, base)
    row = next(r for r in rows if r["metric"] == "tau_s std")
    assert row["baseline"] == pytest.approx(0.003) and row["result"] == pytest.approx(0.00573)
    assert row["verdict"] == "worse" and row["pairing"] == "paired"
    assert row["correlation"] == pytest.approx(0.9, abs=1e-9)
    assert row["ratio_bounds"][0] > gate.MARGIN
    table = gate.format_table(rows)
    assert "Pitman-Morgan" in table and "0.9" in table and "tau_s std" in table


@pytest.mark.slow
def test_a_1_2x_scaling_on_the_same_draws_is_flagged_in_80_of_100():
    hits = sum(_flagged(*_trial(t, lambda q, d, rng: 1.2 * d if q == "tau_s" else d))
               for t in range(TRIALS))
    assert hits >= 80, hits


def test_a_tiny_change_on_perfectly_correlated_runs_is_not_a_regression():
    # 1 % wider on the same draws: significant (correlation 1) but inside the 5 % margin
    cand, base = _trial(3, lambda q, d, rng: 1.01 * d if q == "tau_s" else d)
    row = next(r for r in gate.compare(cand, base) if r["metric"] == "tau_s std")
    assert row["p"] < 1e-6 and row["verdict"] == "same"
    assert row["ratio_bounds"][0] == pytest.approx(1.01, rel=1e-6)


def test_other_seeds_get_the_independent_comparison_labelled():
    cand, _ = _trial(5, lambda q, d, rng: d)
    _, base = _trial(6, lambda q, d, rng: d)
    found = gate.assess(cand, base)
    assert {r["pairing"] for r in found["rows"]} == {"independent"}
    assert any(r["test"] == "F (kurtosis-adjusted)" for r in found["rows"])
    assert found["pairing"] == {"noise.level=0.1": "other seed (5 vs 6)"}
    text = gate.format_sensitivity(found)
    assert "independent in the others (other seed (5 vs 6))" in text
    # an old baseline (no per-run block) is compared independently too
    old = json.loads(json.dumps(base))
    for c in old["cases"]:
        del c["per_run"]
    assert {r["pairing"] for r in gate.compare(cand, old)} == {"independent"}


def test_the_gate_says_what_it_can_see_and_how_many_seeds_it_needs():
    cand, base = _trial(7, lambda q, d, rng: 0.97 * d + math.sqrt(1 - 0.97**2)
                        * rng.standard_normal(len(d)))
    found = gate.assess(cand, base)
    sens = {s["quantity"]: s for s in found["sensitivity"]}
    assert set(sens) == set(QS)
    for s in sens.values():  # between the margin and a ratio no 30-seed gate misses
        assert gate.MARGIN < s["detectable_std_ratio"] < 1.6 and s["pairing"] == "paired"
        # at the detectable ratio the predicted power is 80 % by construction
        power = paired.std_ratio_power(s["detectable_std_ratio"], s["n"], s["n"],
                                       s["correlation"], s["kurtosis"],
                                       gate.ALPHA / found["figures"])
        assert power == pytest.approx(gate.POWER, abs=1e-9)
    text = gate.format_sensitivity(found)
    assert "smallest std change flagged with 80% power" in text and "tau_s" in text
    need = gate.seeds_needed(found, 1.2)
    detect_30 = max(s["detectable_std_ratio"] for s in sens.values())
    for n in need.values():  # 1.2 is below what 30 seeds see here: more seeds are needed
        assert n is not None and (n > SEEDS) == (detect_30 > 1.2)
    assert gate.seeds_needed(found, 1.04) == dict.fromkeys(QS)  # within the margin
    # fewer seeds than a paired gate: the independent comparison needs many more
    rho = sens["tau_s"]["correlation"]
    assert paired.seeds_for(1.2, 0.0) > 5 * paired.seeds_for(1.2, rho)


def test_refused_runs_are_compared_by_mcnemar():
    rng = np.random.default_rng(11)
    d = {q: SD[q] * rng.standard_normal(SEEDS) for q in QS}
    base = _case(d, seed=1)
    lost = [k >= 12 for k in range(SEEDS)]  # 18 of 30 runs now refused, none gained
    cand = _case(d, seed=1, accepted=[not x for x in lost])
    rows = gate.compare(cand, base)
    row = next(r for r in rows if r["metric"] == "accepted fraction")
    assert row["test"] == "McNemar exact" and row["lost"] == 18 and row["gained"] == 0
    assert row["p"] == pytest.approx(2 * 0.5**18) and row["verdict"] == "worse"
    assert row["refused"] == {"on_bound": 18} and row["refused_baseline"] == {}
    assert "18 runs newly refused, 0 newly accepted; refused now: on_bound 18" in \
        gate.format_table(rows)
    # the estimates of the runs accepted in both are identical: same at once
    assert all(r["verdict"] == "same" for r in rows if r["metric"] != "accepted fraction")


@pytest.mark.parametrize(("part", "value", "message"), [
    ("accepted", [1] * SEEDS, "per_run.accepted: must be a list of 30 booleans"),
    ("run_index", [-1] * SEEDS, "per_run.run_index: must hold integers >= 0"),
    ("estimate", {"tau_s": [0.1] * 29}, "per_run.estimate.tau_s: must be a list of 30 numbers"),
])
def test_a_malformed_per_run_block_names_its_field(part, value, message):
    _, base = _trial(0, lambda q, d, rng: d)
    base["cases"][0]["per_run"][part] = value
    with pytest.raises(gate.GateError, match=f"b.json: cases\\[0\\].{message}"):
        gate.check_document(base, "b.json", "baseline")


def test_holm_and_the_robust_pitman_morgan_against_their_definitions():
    p = [0.01, 0.04, 0.03, 0.005]
    # Holm 1979: sorted 0.005, 0.01, 0.03, 0.04 -> 4 x, 3 x, 2 x, 1 x, made monotone
    assert paired.holm(p) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    rng = np.random.default_rng(3)
    x = rng.standard_normal(40)
    y = 0.5 * x + rng.standard_normal(40)
    # the plain Pitman-Morgan statistic r sqrt(n - 2) / sqrt(1 - r^2) of u = x + y, v = y - x
    # and the HC4 form agree in sign; the bounds bracket the sample ratio
    lo, hi = paired.std_ratio_bounds(x, y)
    ratio = np.std(y, ddof=1) / np.std(x, ddof=1)
    assert lo < ratio < hi
    # the statistic at the bound is the one-sided 99 % t quantile (inversion of the test)
    assert paired._pm_statistic(x, y, lo) == pytest.approx(stats.t.isf(0.01, 38), rel=1e-6)
    # an exact multiple: the ratio is known without scatter
    assert paired.std_ratio_bounds(x, 1.3 * x) == pytest.approx((1.3, 1.3), rel=1e-9)


# --- end to end: `check` on a small real study with plugin identifiers ----------------------

PLUGIN = '''
"""Gate test identifiers: czt-eem-oem, its tau deviation from TAU_REF scaled by SCALE."""

from bench import identify

DESCRIPTION = "czt-eem-oem with its delay deviation scaled (gate test)"
SCALE = {scale}
TAU_REF = {tau_ref}


def identify_scaled(record, settings):
    est = identify.IDENTIFIERS["czt-eem-oem"](record, settings)
    est.theta = est.theta.copy()
    est.theta[4] = TAU_REF + SCALE * (est.theta[4] - TAU_REF)
    return est
'''

SCENARIO = """\
schema_version = 1
name = "gate-e2e"
seed = 7
seeds = 30

[plant]
model = "{model}"

[input]
kind = "3211"
pulse_s = 1.5
start_s = 1.0

[record]
rate_hz = 32.0
duration_s = 30.0

[noise]
level = 0.1

[identify]
method = "gate-demo"
points = 100
"""


def _site(folder: Path, scale: float, tau_ref: float) -> Path:
    folder.mkdir(parents=True)
    (folder / "loes_gate_demo.py").write_text(PLUGIN.format(scale=scale, tau_ref=tau_ref))
    info = folder / "loes_gate_demo-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: loes-gate-demo\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(
        "[loes_bench.identifiers]\ngate-demo = loes_gate_demo:identify_scaled\n")
    return folder


def _bench(args, site: Path, cwd: Path):
    env = {**os.environ, "PYTHONPATH": str(site), "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-m", "bench", *map(str, args)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=900)


@pytest.mark.slow
def test_check_end_to_end_pairs_a_plugin_identifier_with_its_baseline(tmp_path):
    root = Path(__file__).resolve().parent.parent
    scen = tmp_path / "gate.toml"
    scen.write_text(SCENARIO.format(model=(root / "models" / "f14.toml").as_posix()))
    plain = _site(tmp_path / "plain", 1.0, 0.0)
    proc = _bench(["run", scen, "--out", tmp_path / "a", "--workers", "1"], plain, tmp_path)
    assert proc.returncode == 0, proc.stderr
    baseline = tmp_path / "baseline.json"
    proc = _bench(["check", tmp_path / "a", "--baseline", baseline], plain, tmp_path)
    assert proc.returncode == 1 and "created it" in proc.stderr
    doc = json.loads(baseline.read_text())
    case = doc["cases"][0]
    assert doc["seed"] == 7 and len(case["per_run"]["run_index"]) == 30
    assert set(case["per_run"]["estimate"]) >= {"zeta", "omega_rad_s", "tau_s"}
    tau_truth = json.loads((tmp_path / "a" / "results.json").read_text())["cases"][0][
        "truth"]["tau_s"]
    wide = _site(tmp_path / "wide", 1.5, tau_truth)
    proc = _bench(["run", scen, "--out", tmp_path / "b", "--workers", "1"], wide, tmp_path)
    assert proc.returncode == 0, proc.stderr
    proc = _bench(["check", tmp_path / "b", "--baseline", baseline, "--seeds-for", "1.2",
                   "--json", tmp_path / "gate.json"], wide, tmp_path)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    out = proc.stdout
    assert "tau_s std" in out and "Pitman-Morgan" in out and "(paired)" in out
    assert "paired on the same noise draws in 1 of 1 cases" in out
    assert "smallest std change flagged with 80% power" in out and "seeds for the gate" in out
    report = json.loads((tmp_path / "gate.json").read_text())
    row = next(r for r in report["rows"] if r["metric"] == "tau_s std")
    assert row["verdict"] == "worse" and row["correlation"] == pytest.approx(1.0, abs=1e-6)
    assert row["ratio_bounds"][0] == pytest.approx(1.5, rel=1e-3)
    # the same identifier again: identical runs, same at once, pass
    proc = _bench(["check", tmp_path / "a", "--baseline", baseline], plain, tmp_path)
    assert proc.returncode == 0 and "-> pass" in proc.stdout


def test_check_prints_the_sensitivity_and_the_seeds_it_needs(capsys, tmp_path):
    from bench.cli import main

    cand, base = _trial(9, lambda q, d, rng: 0.95 * d + math.sqrt(1 - 0.95**2)
                        * rng.standard_normal(len(d)))
    (tmp_path / "r.json").write_text(json.dumps(cand))
    (tmp_path / "b.json").write_text(json.dumps(base))
    args = ["check", str(tmp_path / "r.json"), "--baseline", str(tmp_path / "b.json")]
    assert main([*args, "--seeds-for", "1.3"]) == 0
    out = capsys.readouterr().out
    assert "paired on the same noise draws in 1 of 1 cases" in out
    assert "Holm over 8 figures" in out
    for q in QS:
        assert f"  {q}" in out
    assert "seeds for the gate to flag a std ratio x1.3" in out and "-> pass" in out
    assert main([*args, "--margin", "0.9"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--margin: must be at least 1" in err
