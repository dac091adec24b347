"""The form owns what is scored (bench.forms.Form.scored) and the robust honesty figures of every
statistic (bench.score.stats): robust std, median standard error, coverage, clusters."""

from __future__ import annotations

import numpy as np
import pytest

from bench import forms
from bench.score import stats


def test_scored_quantities_per_form():
    # CONTRACT "Scored quantities per form": the q form's four in Table 2's order first
    assert forms.get("q").scored_names == ("zeta", "omega_rad_s", "tau_s", "inv_t_theta2_rad_s")
    assert forms.get("q").headline_names == ("zeta", "omega_rad_s", "tau_s")
    assert forms.get("p").scored_names == ("l_p", "t_r_s", "tau_p_s")
    assert forms.get("beta").scored_names[:2] == ("zeta_d", "omega_d_rad_s")
    assert "n_alpha_per_rad" in forms.get("q+nz").scored_names
    lateral = forms.get("lateral").scored_names
    assert set(forms.get("p").scored_names) <= set(lateral)
    assert {"zeta_d", "omega_d_rad_s"} <= set(lateral)
    for form in forms.FORMS.values():  # every scored quantity is a result key of its form
        assert set(form.scored_names) <= {*form.params, *form.derived_names}, form.name
        assert form.has_crlb == (form.name == "q")  # bench.score.crlb bounds the q form only
    assert forms.QUANTITIES["tau_p_s"].label == "tau_p (ms)"
    assert forms.of({}) is forms.get("q") and forms.of({"form": "p"}) is forms.get("p")


def test_robust_std_is_the_normal_std_and_blind_to_runaways():
    rng = np.random.default_rng(7)
    x = rng.normal(0.0, 2.0, 20000)
    assert stats.robust_std(x) == pytest.approx(2.0, rel=0.02)  # 1.4826 MAD = sigma
    x[:50] = 1e6  # runaways move the std by orders of magnitude, the robust std by < 1 %
    assert stats.robust_std(x) == pytest.approx(2.0, rel=0.03)
    assert np.std(x) > 1e4


@pytest.mark.parametrize("n", [50, 100, 200])
def test_clusters_find_two_separated_modes(n):
    rng = np.random.default_rng(n)
    for weight in (0.5, 0.8):
        k = int(weight * n)
        x = np.concatenate([rng.normal(0.0, 1.0, k), rng.normal(20.0, 1.0, n - k)])
        assert stats.clusters(rng.permutation(x)) == [k, n - k]
    three = np.concatenate([rng.normal(c, 1.0, n // 3) for c in (0.0, 25.0, 50.0)])
    assert stats.clusters(three) == [n // 3] * 3


def test_heavy_tails_and_runaways_are_not_clusters():
    rng = np.random.default_rng(3)
    flagged = []
    for n in (50, 100, 200):
        for _ in range(100):
            for name, x in (("normal", rng.normal(size=n)), ("t2", rng.standard_t(2, n)),
                            ("cauchy", rng.standard_cauchy(n)),
                            ("lognormal", rng.lognormal(0.0, 1.0, n))):
                if len(stats.clusters(x)) > 1:
                    flagged.append((name, n))
    assert not flagged
    runaways = np.concatenate([rng.normal(size=196), [50.0, 60.0, 70.0, 80.0]])
    assert stats.clusters(runaways) == [200]  # fewer than 10 % of the runs: not a cluster
    assert stats.clusters(np.full(30, 0.25)) == [30]  # identical (noise-free) runs


def _runs(x, se):
    return [{"converged": True, "estimate": {"l_p": a, "t_r_s": a, "tau_p_s": a},
             "std_error": {"l_p": s, "t_r_s": s, "tau_p_s": s}} for a, s in zip(x, se, strict=True)]


def test_case_stats_loop_over_the_form_and_add_the_robust_figures():
    rng = np.random.default_rng(11)
    n, sigma = 4000, 0.1
    x = 2.6 + 0.05 + rng.normal(0.0, sigma, n)  # biased by 5 sigma: coverage is of the MC mean
    truth = {"form": "p", "l_p": 2.6, "t_r_s": 2.6, "tau_p_s": 2.6}
    st = stats.case_stats(_runs(x, np.full(n, sigma)), truth)
    assert tuple(st) == forms.get("p").scored_names
    s = st["l_p"]
    assert s["std_error_median"] == sigma
    assert s["error_bar_ratio_robust"] == pytest.approx(1.0, abs=0.05)
    assert s["error_bar_ratio"] == pytest.approx(1.0, abs=0.05)
    assert s["coverage_95"] == pytest.approx(0.95, abs=0.015)
    assert "clusters" not in s
    # error bars half the scatter: ratio 2, coverage that of +-0.98 sigma (67 %)
    half = stats.case_stats(_runs(x, np.full(n, sigma / 2)), truth)["l_p"]
    assert half["error_bar_ratio_robust"] == pytest.approx(2.0, abs=0.1)
    assert half["coverage_95"] == pytest.approx(0.673, abs=0.03)


def test_case_stats_flag_a_bimodal_case():
    rng = np.random.default_rng(5)
    x = np.concatenate([rng.normal(1.0, 0.01, 70), rng.normal(2.0, 0.01, 30)])
    st = stats.case_stats(_runs(x, np.full(100, 0.01)), {"form": "p", "l_p": 1.0, "t_r_s": 1.0,
                                                        "tau_p_s": 1.0})
    assert st["l_p"]["clusters"] == [70, 30]


def test_summary_flags_a_clustered_case_and_shows_the_robust_figures():
    from bench.report import tables
    from bench.report.blocks import to_markdown

    rng = np.random.default_rng(9)
    truth = {"form": "p", "l_p": 2.6, "t_r_s": 0.45, "tau_p_s": 0.08, "cost": 0.0}
    x = np.concatenate([rng.normal(2.6, 0.01, 60), rng.normal(3.6, 0.01, 40)])
    runs = [{"converged": True, "estimate": {"l_p": a, "t_r_s": 0.45 + 1e-3 * b,
                                             "tau_p_s": 0.08 + 1e-4 * b},
             "std_error": {"l_p": 0.01, "t_r_s": 1e-3, "tau_p_s": 1e-4}}
            for a, b in zip(x, rng.normal(size=100), strict=True)]
    case = {"params": {"noise.level": 0.1}, "label": "", "truth": truth, "runs": 100,
            "converged": 100, "stats": stats.case_stats(runs, truth), "seconds_per_run": 0.1}
    doc = {"scenario": "s", "scenario_digest": "d", "seed": 0, "seeds": 100, "cases": [case]}
    text = to_markdown(tables._summary_blocks(doc, "t"))
    assert "clusters 60/40" in text  # not one mean of the two clusters
    assert "robust ratio L_p/T_R/tau_p" in text and "coverage % L_p/T_R/tau_p" in text
    assert "Cases with clustered estimates (not summarised by one mean): 10 % noise: L_p [60, 40]" \
        in text
