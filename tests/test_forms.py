"""LOES forms (bench.forms): their algebra, and their recovery by the identifiers claiming them."""

from __future__ import annotations

import re

import numpy as np
import pytest

from bench import forms, loes

# one LOES per form, with the values of a fighter in cruise (pitch: the F-14 example's order
# of magnitude; lateral: a roll mode of 0.5 s and a Dutch roll at 2.5 rad/s)
EXAMPLES = {
    "q": [1.2, 0.9, 1.4, 4.0, 0.08],
    "nz": [3.0, 1.4, 4.0, 0.1],
    "q+nz": [1.2, 0.9, 1.4, 4.0, 0.08, 3.5, 0.12],
    "p": [2.6, 0.5, 0.05],
    "p-dr": [2.6, 0.5, 0.05, 0.25, 2.2, 0.2, 2.5],
    "beta": [0.4, 0.1, 0.2, 2.5, 0.06],
    "lateral": [2.6, 0.5, 0.05, 0.25, 2.2, 0.2, 2.5, 0.02, 0.3, 0.4, 0.07],
}
OMEGA = np.linspace(0.1, 10.0, 60)


def test_every_form_has_an_example():
    assert set(EXAMPLES) == set(forms.FORMS)


@pytest.mark.parametrize("name", list(EXAMPLES))
def test_sensitivities_match_central_differences(name):
    form, theta = forms.get(name), np.array(EXAMPLES[name])
    g, jac = form.sensitivities(theta, OMEGA)
    np.testing.assert_array_equal(g, form.response(theta, OMEGA))
    assert jac.shape == (form.n_outputs, len(OMEGA), form.n_params)
    for i in range(form.n_params):
        h = 1e-6 * max(abs(theta[i]), 1e-3)
        up, down = theta.copy(), theta.copy()
        up[i] += h
        down[i] -= h
        fd = (form.response(up, OMEGA) - form.response(down, OMEGA)) / (2 * h)
        # central differences: truncation ~h^2, rounding ~eps/h relative
        np.testing.assert_allclose(jac[:, :, i], fd, rtol=1e-5, atol=1e-8)


@pytest.mark.parametrize("name", list(EXAMPLES))
def test_coefficients_round_trip_and_exact_equation_error(name):
    form, theta = forms.get(name), np.array(EXAMPLES[name])
    taus = theta[list(form.delay_index)]
    nums, den = form.polynomials(theta)
    np.testing.assert_allclose(form.from_coefficients(nums, den, taus), theta, rtol=1e-12)
    u = np.exp(-1j * OMEGA) * (1 + 0.5j)
    ys = form.response(theta, OMEGA) * u
    nums, den, resid = forms.equation_error(form, u, ys, OMEGA, taus)
    # noise-free data of the form itself: the linear equation error is exact to rounding
    np.testing.assert_allclose(form.from_coefficients(nums, den, taus), theta, rtol=1e-9)
    assert form.is_stable(theta) and form.within_bounds(theta)


def test_q_form_is_the_loes_module():
    form, theta = forms.get("q"), np.array(EXAMPLES["q"])
    assert form.params == loes.PARAMS and form.derived_names == loes.DERIVED
    np.testing.assert_array_equal(form.bounds(0.3)[0], loes.bounds(0.3)[0])
    np.testing.assert_array_equal(form.bounds(0.3)[1], loes.bounds(0.3)[1])
    np.testing.assert_array_equal(form.response(theta, OMEGA)[0], loes.response(theta, OMEGA))
    h = loes.response(theta * [1.1, 1, 1, 1, 1], OMEGA)
    assert form.mil_std_cost(theta, OMEGA, h) == pytest.approx(
        loes.mil_std_cost(theta, OMEGA, h), rel=1e-13)
    assert form.as_dict(theta) == loes.as_dict(theta)


def test_contract_names():
    assert forms.get("p").params == ("l_p", "t_r_s", "tau_p_s")
    for name in ("p-dr", "beta", "lateral"):
        assert {"zeta_d", "omega_d_rad_s"} <= set(forms.get(name).params)
    assert forms.get("q+nz").outputs == ("q", "nz")
    assert forms.get("lateral").outputs == ("p", "beta")


def test_form_problems_name_the_rule():
    assert "unknown form 'qnz'" in forms.form_problem("qnz")
    assert "did you mean" in forms.form_problem("q+n")
    assert "needs 2 output(s) (q, nz), got 1" in forms.form_problem("q+nz", 1)
    assert forms.form_problem("q", 1) is None
    with pytest.raises(KeyError, match="unknown form"):
        forms.get("roll")


def test_unstable_denominator_is_not_stable():
    form = forms.get("p-dr")
    theta = np.array(EXAMPLES["p-dr"])
    nums, den = form.polynomials(theta)
    assert form.is_stable(theta)
    assert form.from_coefficients(nums, den * [1, -1, 1, -1], [0.05]) is None


def _form_record(name, kind="3211", **input_params):
    """Noise-free record of a plant that is itself the LOES ``EXAMPLES[name]``: one exact tf
    simulation per output (numerator, shared denominator, own delay), 32 Hz, 30 s."""
    from bench.inputs import make_input
    from bench.plants.tf import TfPlant
    from bench.record import Record

    form, theta = forms.get(name), np.array(EXAMPLES[name])
    nums, den = form.polynomials(theta)
    t = np.arange(30 * 32) / 32.0
    u = make_input(kind, t, **input_params)
    ys = [TfPlant(num=n, den=den, delay_s=float(theta[i])).simulate(t, u).outputs
          for n, i in zip(nums, form.delay_index, strict=True)]
    return Record(t, u, np.column_stack(ys) if len(ys) > 1 else ys[0], "zoh",
                  output_names=form.outputs)


INPUTS = {"3211": {"pulse_s": 1.1}, "sweep": {"sweep_s": 25.0, "freq_start_rad_s": 0.3,
                                              "freq_end_rad_s": 10.0}}


# The lateral pair from the sweep: b2_beta (0.02, the beta numerator's s^2 term, which trades
# with tau_beta_s) comes out 0.8 % off at 32 Hz, where the estimate matches the record's
# transforms better than the true LOES does: the trapezoid transform's error at the top of the
# band, not the optimiser (0.13 % at 128 Hz). Kept as a strict expected failure, not loosened.
CASES = [pytest.param(name, kind, marks=pytest.mark.xfail(
    strict=True, reason="lateral b2_beta 0.8 % off from the sweep at 32 Hz (transform error)"))
    if (name, kind) == ("lateral", "sweep") else (name, kind)
    for name in EXAMPLES for kind in INPUTS]


@pytest.mark.slow
@pytest.mark.parametrize("name,kind", CASES)
def test_czt_eem_oem_recovers_every_form_noise_free(name, kind):
    from bench.identify import czt_eem_oem
    from bench.identify.base import Settings

    form, theta = forms.get(name), np.array(EXAMPLES[name])
    est = czt_eem_oem.identify(_form_record(name, kind, **INPUTS[kind]), Settings(form=name))
    assert est.converged, est.reason
    assert est.form == name and tuple(est.params)[:form.n_params] == form.params
    # issue 14: 0.5 % on every parameter, 1 ms on every delay
    for i, key in enumerate(form.params):
        if key in form.delays:
            assert est.theta[i] == pytest.approx(theta[i], abs=1e-3), key
        else:
            assert est.theta[i] == pytest.approx(theta[i], rel=5e-3), key


def test_single_output_record_stays_valid_and_q_document_unchanged():
    from bench.identify import czt_eem_oem
    from bench.record import Record

    rec = _form_record("q", "3211", pulse_s=1.1)
    assert rec.n_outputs == 1 and rec.output_columns().shape == (1, len(rec.time_s))
    doc = czt_eem_oem.identify(Record(rec.time_s, rec.inputs, rec.outputs, "zoh")).to_dict()
    assert "form" not in doc  # interface v1's document for the q form


@pytest.mark.parametrize("method", ["fft-ls", "time-oe", "cifer-mil"])
def test_other_identifiers_refuse_other_forms(method):
    from bench import identify
    from bench.errors import IdentificationError
    from bench.identify.base import Settings

    assert identify.info(method).forms == ("q",)
    assert identify.form_refusal(method, "q") is None
    with pytest.raises(IdentificationError, match=f"method '{method}' fits only the form"):
        identify.get(method)(_form_record("p", "3211", pulse_s=1.1), Settings(form="p"))
    with pytest.raises(IdentificationError, match="form 'q' needs 1 output"):
        identify.get(method)(_form_record("q+nz", "3211", pulse_s=1.1), Settings())


def test_czt_eem_oem_refuses_an_output_count_not_matching_the_form():
    from bench.errors import IdentificationError
    from bench.identify import czt_eem_oem
    from bench.identify.base import Settings

    with pytest.raises(IdentificationError, match=r"form 'lateral' needs 2 output\(s\)"):
        czt_eem_oem.identify(_form_record("p", "3211", pulse_s=1.1), Settings(form="lateral"))


def _cli(capsys, *argv):
    from bench.cli import main

    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def q_nz_csv(tmp_path):
    rec = _form_record("q+nz", "3211", pulse_s=1.1)
    y = rec.output_columns()
    path = tmp_path / "qnz.csv"
    np.savetxt(path, np.column_stack([rec.time_s, rec.inputs, y[0], y[1]]), delimiter=",",
               header="t,fes,q,nz", comments="")
    return path


def test_identify_two_outputs_from_a_csv(capsys, tmp_path, q_nz_csv):
    import json

    code, _, err = _cli(capsys, "identify", q_nz_csv, "--time", "t", "--input", "fes",
                        "--output", "q", "--output", "nz", "--form", "q+nz", "--hold", "zoh",
                        "--json", tmp_path / "out.json")
    assert code == 0, err
    doc = json.loads((tmp_path / "out.json").read_text())
    assert doc["form"] == "q+nz" and doc["outputs"] == ["q", "nz"]
    assert doc["estimate"]["k_n"] == pytest.approx(3.5, rel=5e-3)
    assert doc["estimate"]["tau_n_s"] == pytest.approx(0.12, abs=1e-3)


@pytest.mark.parametrize("extra,message", [
    (["--output", "q", "--form", "q+nz"], "form 'q+nz' needs 2 output(s) (q, nz), got 1"),
    (["--output", "q", "--output", "nz"], "form 'q' needs 1 output(s) (q), got 2"),
    (["--output", "q", "--output", "nz", "--form", "qnz"], "--form: must be one of"),
    (["--output", "q", "--output", "nz", "--form", "q+nz", "--method", "fft-ls"],
     "method 'fft-ls' fits only the form(s) q"),
    (["--output", "q", "--output", "q", "--form", "q+nz"], "names the column 'q' twice"),
])
def test_identify_bad_form_or_outputs_is_one_line_exit_2(capsys, q_nz_csv, extra, message):
    code, out, err = _cli(capsys, "identify", q_nz_csv, "--time", "t", "--input", "fes", *extra)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and message in err, err


_SCENARIO = """schema_version = 1
name = "qnz"
seeds = 2
[plant]
kind = "tf"
outputs = {outputs}
num = [1.2, 0.9]
den = [1.0, 1.4, 4.0]
delay_s = 0.08
[plant.numerators.nz]
num = [3.5]
delay_s = 0.12
[input]
kind = "3211"
pulse_s = 1.1
[record]
rate_hz = 32.0
duration_s = 30.0
[identify]
form = "{form}"
method = "{method}"
"""


@pytest.mark.parametrize("outputs,form,method,message", [
    ('["q", "nz"]', "q+nz", "czt-eem-oem", None),
    ('["q", "nz"]', "q", "czt-eem-oem", "identify.form: form 'q' needs 1 output(s) (q), got 2"),
    ('["q", "nz"]', "p", "czt-eem-oem", "form 'p' needs 1 output(s)"),
    ('["q", "nz"]', "q+nz", "fft-ls", "identify.form: method 'fft-ls' fits only the form(s) q"),
    ('["q", "nz"]', "roll", "czt-eem-oem", "identify.form: must be one of"),
    ('["q", "nz", "nz"]', "q+nz", "czt-eem-oem", "plant.outputs: names an output twice"),
    ('["q", "az"]', "q+nz", "czt-eem-oem", "plant.numerators.az: missing"),
])
def test_scenario_form_and_outputs(tmp_path, outputs, form, method, message):
    from bench import scenario
    from bench.errors import ScenarioError

    path = tmp_path / "s.toml"
    path.write_text(_SCENARIO.format(outputs=outputs, form=form, method=method))
    if message is None:
        assert scenario.load(path).cases[0].identify["form"] == form
        return
    with pytest.raises(ScenarioError, match=re.escape(message)):
        scenario.load(path)


def test_tf_plant_with_two_outputs_is_the_form_exactly(tmp_path):
    from bench import plants

    table = {"kind": "tf", "outputs": ["q", "nz"], "num": [1.2, 0.9], "den": [1.0, 1.4, 4.0],
             "delay_s": 0.08, "numerators": {"nz": {"num": [3.5], "delay_s": 0.12}}}
    assert plants.validate(table, "s.toml", tmp_path) == []
    plant = plants.build(table, tmp_path, 32.0)
    np.testing.assert_allclose(plant.frequency_response(OMEGA),
                               forms.get("q+nz").response(EXAMPLES["q+nz"], OMEGA), rtol=1e-12)
    rec = _form_record("q+nz", "3211", pulse_s=1.1)
    sim = plant.simulate(rec.time_s, rec.inputs)
    assert sim.outputs.shape == (len(rec.time_s), 2)
    np.testing.assert_array_equal(sim.outputs, rec.outputs)


@pytest.mark.slow
def test_truth_of_every_form_on_its_own_loes():
    from bench.score.truth import form_truth

    for name, theta in EXAMPLES.items():
        form = forms.get(name)
        truth = form_truth(name, lambda w, f=form, t=theta: f.response(t, w))
        # the plant is the LOES: J is rounding and every parameter is found
        assert truth.cost < 1e-20, name
        np.testing.assert_allclose(truth.theta, theta, rtol=1e-9, atol=1e-12)
        assert truth.to_dict().get("form", "q") == name


def test_stacked_outputs_clear_the_residual_of_each_outputs_mismatch():
    # a merge once sized the stacked input (outputs, n) by its first axis, so the multi-output
    # covariance kept the plant-LOES mismatch in its noise estimate (error bars 1.6-2.1x too large)
    from bench.identify import czt_eem_oem

    omega = np.linspace(0.1, 10.0, 200)
    u = np.exp(-1j * omega) / (1j * omega + 1.0)
    one = czt_eem_oem._mismatch_directions(omega, u, 5)
    two = czt_eem_oem._mismatch_directions(omega, np.tile(u, (2, 1)), 7)
    assert one is not None and two is not None
    assert two.shape == (2 * one.shape[0], 2 * one.shape[1])


def test_lateral_pair_composes_its_start_from_the_p_and_beta_fits():
    # issue 21: the lateral pair's joint fit also starts from the p and beta forms' own fits,
    # and keeps the start whose first fit reaches the lower output-error cost
    from bench.identify import czt_eem_oem
    from bench.identify.base import Settings

    lateral = forms.get("lateral")
    assert lateral.parts == ("p", "beta")
    p, beta = np.array([2.6, 0.5, 0.05]), np.array([0.4, 0.1, 0.2, 2.5, 0.06])
    theta = lateral.compose([p, beta])
    nums, den = lateral.polynomials(theta)
    # p: the Dutch roll cancels; beta: (b1 s + b0)(s + 1/t_r) over the same cubic
    np.testing.assert_allclose(forms.get("p").response(p, OMEGA)[0],
                               lateral.response(theta, OMEGA)[0], rtol=1e-9)
    np.testing.assert_allclose(forms.get("beta").response(beta, OMEGA)[0],
                               lateral.response(theta, OMEGA)[1], rtol=1e-9)
    assert lateral.compose([p, None]) is None and forms.get("q").compose([]) is None
    record = _form_record("lateral", "3211", pulse_s=1.1)
    start = czt_eem_oem._composed_start(lateral, record, Settings(form="lateral"))
    assert start is not None and lateral.within_bounds(start)
