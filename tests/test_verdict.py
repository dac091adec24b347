"""Tests of bench.score.verdict: MIL-STD-1797A short-term pitch Levels and the LOES mismatch
envelopes.

Boundary tests put a value at each limit (on the limit is the better Level), just inside and just
outside it; "just" is a relative step of 1e-6, far above rounding (1e-16) and far below any gap
between two limits.
"""

import math

import numpy as np
import pytest

from bench.errors import BenchError
from bench.score.verdict import (
    ALTITUDE_NOTE_M,
    REASONS,
    Verdict,
    VerdictInputError,
    level_fractions,
    mismatch_cost,
    mismatch_envelopes,
    n_alpha_from_airspeed,
    verdict,
    within_envelopes,
)

STEP = 1e-6
# A LOES that is Level 1 on every criterion in every category, to vary one input at a time:
# CAP = 4 / 4 = 1, omega 2 rad/s and n/alpha 4 g/rad clear every floor (Category C's 0.853, 2.7).
GOOD = {"zeta": 0.7, "omega_rad_s": 2.0, "tau_s": 0.0, "n_alpha_g_per_rad": 4.0}


def _level(criterion, category="A", aircraft_class="IV", **changes):
    return verdict(**{**GOOD, **changes, "category": category},
                   aircraft_class=aircraft_class).criteria[criterion]


def _below(x):
    return x * (1.0 - STEP)


def _above(x):
    return x * (1.0 + STEP)


# --- damping: MIL-F-8785C Table IV -------------------------------------------------------------
# (category, lower limit, upper limit, Level inside, Level just below, Level just above)
DAMPING_LIMITS = [
    ("A", 0.35, 1.30, 1, 2, 2),
    ("A", 0.25, 2.00, 2, 3, 3),
    ("A", 0.15, None, 3, 4, None),
    ("B", 0.30, 2.00, 1, 2, 3),
    ("B", 0.20, None, 2, 3, None),  # its maximum 2.00 is Level 1's, tested in the row above
    ("B", 0.15, None, 3, 4, None),
    ("C", 0.35, 1.30, 1, 2, 2),
    ("C", 0.25, 2.00, 2, 3, 3),
    ("C", 0.15, None, 3, 4, None),
]


@pytest.mark.parametrize(("category", "low", "high", "inside", "below", "above"), DAMPING_LIMITS)
def test_damping_level_at_and_around_each_limit(category, low, high, inside, below, above):
    assert _level("damping", category, zeta=low) == inside
    assert _level("damping", category, zeta=_above(low)) == inside
    assert _level("damping", category, zeta=_below(low)) == below
    if high is not None:
        assert _level("damping", category, zeta=high) == inside
        assert _level("damping", category, zeta=_below(high)) == inside
        assert _level("damping", category, zeta=_above(high)) == above


@pytest.mark.parametrize("category", ["A", "B", "C"])
def test_damping_above_two_is_level_3_and_zero_is_worse(category):
    assert _level("damping", category, zeta=5.0) == 3
    assert _level("damping", category, zeta=0.0) == 4


# --- CAP: MIL-F-8785C Figures 1-3 ----------------------------------------------------------------
# omega = 6 rad/s (omega^2 = 36 exactly) and n/alpha = 36 / CAP reproduce every CAP limit below
# exactly in floating point (asserted), and clear every omega and n/alpha floor.
OMEGA_CAP = 6.0
CAP_LIMITS = [
    # (category, CAP limit, Level on it and on its inner side, Level just outside)
    ("A", 0.28, 1, 2),
    ("A", 3.6, 1, 2),
    ("A", 0.16, 2, 4),
    ("A", 10.0, 2, 3),
    ("B", 0.085, 1, 2),
    ("B", 3.6, 1, 2),
    ("B", 0.038, 2, 4),
    ("B", 10.0, 2, 3),
    ("C", 0.16, 1, 2),
    ("C", 3.6, 1, 2),
    ("C", 0.096, 2, 4),
    ("C", 10.0, 2, 3),
]


@pytest.mark.parametrize(("category", "cap", "on", "outside"), CAP_LIMITS)
def test_cap_level_at_and_around_each_limit(category, cap, on, outside):
    n_alpha = OMEGA_CAP**2 / cap
    assert OMEGA_CAP**2 / n_alpha == cap  # the test really sits on the limit
    upper = cap >= 3.6
    inner, outer = (_above, _below) if upper else (_below, _above)  # of n/alpha
    assert _level("cap", category, omega_rad_s=OMEGA_CAP, n_alpha_g_per_rad=n_alpha) == on
    assert _level("cap", category, omega_rad_s=OMEGA_CAP, n_alpha_g_per_rad=inner(n_alpha)) == on
    assert (
        _level("cap", category, omega_rad_s=OMEGA_CAP, n_alpha_g_per_rad=outer(n_alpha)) == outside
    )


# (category, floor name, floor, fixed input, Level on the floor and above it, Level just below)
# The fixed input keeps CAP inside the box of the Level on the floor.
FLOORS = [
    ("A", "omega_rad_s", 1.0, {"n_alpha_g_per_rad": 1.0}, 1, 2),  # CAP 1.0
    ("A", "omega_rad_s", 0.6, {"n_alpha_g_per_rad": 1.0}, 2, 3),  # CAP 0.36
    ("C", "omega_rad_s", 0.853, {"n_alpha_g_per_rad": 3.0}, 1, 2),  # CAP 0.24
    # Figure 3's "omega_sp shall always exceed 0.6 rad/s" is Level 3's (Level 2 has its n/alpha
    # floor instead): at n/alpha 1.5 (below Level 2's 1.7) the point is Level 3 down to 0.6
    ("C", "omega_rad_s", 0.6, {"n_alpha_g_per_rad": 1.5}, 3, 4),  # CAP 0.24
    ("C", "n_alpha_g_per_rad", 2.7, {"omega_rad_s": 1.0}, 1, 2),  # CAP 0.37
    ("C", "n_alpha_g_per_rad", 1.7, {"omega_rad_s": 1.0}, 2, 3),  # CAP 0.59
]


@pytest.mark.parametrize(("category", "name", "floor", "fixed", "on", "below"), FLOORS)
def test_cap_floors_on_omega_and_n_alpha(category, name, floor, fixed, on, below):
    assert _level("cap", category, **fixed, **{name: floor}) == on
    assert _level("cap", category, **fixed, **{name: _above(floor)}) == on
    assert _level("cap", category, **fixed, **{name: _below(floor)}) == below


def test_category_b_has_no_omega_floor():
    assert _level("cap", "B", omega_rad_s=0.1, n_alpha_g_per_rad=0.1) == 1  # CAP 0.1


# --- time delay: MIL-F-8785C 3.5.3 ---------------------------------------------------------------
@pytest.mark.parametrize("category", ["A", "B", "C"])
@pytest.mark.parametrize(("limit_s", "on", "above"), [(0.10, 1, 2), (0.20, 2, 3), (0.25, 3, 4)])
def test_time_delay_level_at_and_around_each_limit(category, limit_s, on, above):
    assert _level("time_delay", category, tau_s=limit_s) == on
    assert _level("time_delay", category, tau_s=_below(limit_s)) == on
    assert _level("time_delay", category, tau_s=_above(limit_s)) == above


def test_zero_time_delay_is_level_1():
    assert _level("time_delay", tau_s=0.0) == 1


# --- overall -------------------------------------------------------------------------------------
def test_overall_level_is_the_worst_criterion():
    v = verdict(0.30, 2.0, 0.15, 4.0, "A")  # damping 2, CAP 1, time delay 2
    assert dict(v.criteria) == {"damping": 2, "cap": 1, "time_delay": 2}
    assert v.level == 2
    assert verdict(0.7, 2.0, 0.30, 4.0, "B").level == 4


def test_f14_loes_of_the_paper_is_level_1_in_category_a():
    # Sea level, Mach 0.18: V = 61.3 m/s; 1/T_theta2 ~ 0.5 rad/s.
    n_alpha = n_alpha_from_airspeed(61.3, 0.5)
    assert n_alpha == pytest.approx(61.3 * 0.5 / 9.80665, rel=1e-15)
    v = verdict(0.641, 1.034, 0.0627, n_alpha, "A", inv_t_theta2_rad_s=0.5)
    assert v.cap == pytest.approx(1.034**2 / n_alpha, rel=1e-15)
    assert 0.28 < v.cap < 3.6
    assert dict(v.criteria) == {"damping": 1, "cap": 1, "time_delay": 1}
    assert v.level == 1


def test_to_dict_is_the_contract_document():
    doc = verdict(0.641, 1.034, 0.0627, 3.1, "A").to_dict()
    assert {k: doc[k] for k in ("schema_version", "category", "level", "criteria")} == {
        "schema_version": 1,
        "category": "A",
        "level": 1,
        "criteria": {"damping": 1, "cap": 1, "time_delay": 1},
    }
    assert doc["inputs"]["n_alpha_g_per_rad"] == 3.1
    assert type(doc["criteria"]) is dict


def test_verdict_is_frozen():
    v = verdict(**GOOD, category="C", aircraft_class="IV")
    assert isinstance(v, Verdict)
    with pytest.raises(AttributeError):
        v.level = 3
    with pytest.raises(TypeError):
        v.criteria["cap"] = 4


def test_level_fractions():
    assert level_fractions([1, 1, 2, 4]) == {1: 0.5, 2: 0.25, 3: 0.0, 4: 0.25}
    fractions = level_fractions(iter([3] * 7))
    assert fractions == {1: 0.0, 2: 0.0, 3: 1.0, 4: 0.0}


# --- envelopes and cost --------------------------------------------------------------------------
# Regression values of the MIL-STD-1797A envelope functions (checked by hand at 1 rad/s: upper
# gain |(19.63 + 31.61j) / (0.84 + 27.14j)| = 1.370 -> 2.74 dB). atol 1e-3 dB / deg: four digits.
ENVELOPE_VALUES = [
    # omega, gain upper, gain lower, phase upper, phase lower
    (0.1, 16.9260, -6.6239, 136.4841, -56.6120),
    (1.0, 2.7367, -1.6530, 30.3925, -14.0706),
    (10.0, 3.4865, -3.5657, 23.7533, -44.1692),
]


@pytest.mark.parametrize(("omega", "g_up", "g_low", "p_up", "p_low"), ENVELOPE_VALUES)
def test_envelope_values(omega, g_up, g_low, p_up, p_low):
    env = mismatch_envelopes([omega])
    assert env["gain_upper_db"][0] == pytest.approx(g_up, abs=1e-3)
    assert env["gain_lower_db"][0] == pytest.approx(g_low, abs=1e-3)
    assert env["phase_upper_deg"][0] == pytest.approx(p_up, abs=1e-3)
    assert env["phase_lower_deg"][0] == pytest.approx(p_low, abs=1e-3)


def test_envelopes_enclose_zero_mismatch_over_the_fitting_band():
    omega = np.logspace(-1, 1, 200)
    env = mismatch_envelopes(omega)
    assert set(env) == {"gain_upper_db", "gain_lower_db", "phase_upper_deg", "phase_lower_deg"}
    assert np.all(env["gain_lower_db"] < 0.0) and np.all(env["gain_upper_db"] > 0.0)
    assert np.all(env["phase_lower_deg"] < 0.0) and np.all(env["phase_upper_deg"] > 0.0)
    assert within_envelopes(omega, np.zeros(200), np.zeros(200)).all()


def test_within_envelopes_is_inclusive_and_checks_gain_and_phase():
    omega = np.array([1.0, 1.0, 1.0, 1.0])
    env = mismatch_envelopes(omega)
    dgain = np.array([env["gain_upper_db"][0], _above(env["gain_upper_db"][0]), 0.0, 0.0])
    dphase = np.array([0.0, 0.0, env["phase_lower_deg"][0], _above(env["phase_lower_deg"][0])])
    assert within_envelopes(omega, dgain, dphase).tolist() == [True, False, True, False]


def test_cost_of_identical_responses_is_zero():
    omega = np.logspace(-1, 1, 20)
    g = 3.0 / (1j * omega + 1.5) * np.exp(-0.06j * omega)
    assert mismatch_cost(omega, g, g) == 0.0


def test_cost_weights_gain_in_db_and_phase_in_deg():
    omega = np.logspace(-1, 1, 25)
    g = 1.0 / (1j * omega + 2.0)
    one_db = 10.0 ** (1.0 / 20.0)
    assert mismatch_cost(omega, g * one_db, g) == pytest.approx(20.0, rel=1e-12)
    ten_deg = np.exp(1j * math.radians(10.0))
    assert mismatch_cost(omega, g * ten_deg, g) == pytest.approx(20.0 * 0.01745 * 100.0, rel=1e-12)


def test_cost_wraps_the_phase_difference():
    omega = np.array([1.0, 2.0])
    g = np.array([-1.0 + 1e-9j, -2.0 + 1e-9j])  # phase just under +180 deg
    g_loes = np.array([-1.0 - 1e-9j, -2.0 - 1e-9j])  # just over -180 deg: 360 deg apart raw
    assert mismatch_cost(omega, g, g_loes) == pytest.approx(0.0, abs=1e-12)
    opposite = mismatch_cost(omega, -g_loes, g_loes)  # exactly 180 deg apart
    assert opposite == pytest.approx(20.0 * 0.01745 * 180.0**2, rel=1e-9)


# --- bad input -----------------------------------------------------------------------------------
BAD_VERDICT_INPUTS = [
    ({"category": "D"}, r"category must be one of A, B, C, got 'D'"),
    ({"category": "a"}, r"category must be one of A, B, C, got 'a'"),
    ({"category": None}, r"category must be given \(A, B or C; no default\), got None"),
    ({"category": "C"}, r"class must be given for Category C \(MIL-F-8785C Figure 3's floors "
                        r"depend on it: one of I, II-C, II-L, III, IV\), got None"),
    ({"zeta": math.nan}, r"zeta must be finite, got nan"),
    ({"zeta": "high"}, r"zeta must be a number \(finite\), got 'high'"),
    ({"omega_rad_s": 0.0}, r"omega_rad_s must be finite and > 0, got 0.0"),
    ({"omega_rad_s": -1.0}, r"omega_rad_s must be finite and > 0, got -1.0"),
    ({"omega_rad_s": math.inf}, r"omega_rad_s must be finite and > 0, got inf"),
    ({"tau_s": -0.01}, r"tau_s must be finite and >= 0, got -0.01"),
    ({"n_alpha_g_per_rad": 0.0}, r"n_alpha_g_per_rad must be finite and > 0, got 0.0"),
    ({"n_alpha_g_per_rad": -3.0}, r"n_alpha_g_per_rad must be finite and > 0, got -3.0"),
    ({"n_alpha_g_per_rad": None}, r"n_alpha_g_per_rad must be given \(finite and > 0\), got None"),
    ({"inv_t_theta2_rad_s": math.inf}, r"inv_t_theta2_rad_s must be finite, got inf"),
    ({"aircraft_class": "V"}, r"class must be one of I, II-C, II-L, III, IV, got 'V'"),
    ({"level3_damping_min_above_20000ft": 0.2},
     r"level3_damping_min_above_20000ft must not exceed the Table IV minimum 0.15, got 0.2"),
    ({"tau_s": True}, r"tau_s must be a number \(finite and >= 0\), got True"),
]


@pytest.mark.parametrize(("changes", "message"), BAD_VERDICT_INPUTS)
def test_bad_verdict_input_raises_one_line_naming_argument_and_rule(changes, message):
    arguments = {**GOOD, "category": "A", **changes}
    with pytest.raises(VerdictInputError, match=f"^{message}$") as caught:
        verdict(**arguments)
    assert "\n" not in str(caught.value)
    assert isinstance(caught.value, BenchError) and isinstance(caught.value, ValueError)


def test_n_alpha_is_a_required_argument():
    with pytest.raises(TypeError, match="n_alpha_g_per_rad"):
        verdict(zeta=0.7, omega_rad_s=2.0, tau_s=0.0, category="A")


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ((0.0, 0.5), r"airspeed_m_s must be finite and > 0, got 0.0"),
        ((61.3, -0.5), r"inv_t_theta2_rad_s must be finite and > 0, got -0.5"),
        ((61.3, 0.5, 0.0), r"g must be finite and > 0, got 0.0"),
    ],
)
def test_bad_n_alpha_from_airspeed_input_raises(arguments, message):
    with pytest.raises(VerdictInputError, match=f"^{message}$"):
        n_alpha_from_airspeed(*arguments)


@pytest.mark.parametrize(
    ("levels", "message"),
    [
        ([], r"levels must hold at least one run, got none"),
        ([1, 5], r"levels must each be one of 1, 2, 3, 4, got 5"),
        ([0], r"levels must each be one of 1, 2, 3, 4, got 0"),
        ([True], r"levels must each be one of 1, 2, 3, 4, got True"),
    ],
)
def test_bad_level_fractions_input_raises(levels, message):
    with pytest.raises(VerdictInputError, match=f"^{message}$"):
        level_fractions(levels)


@pytest.mark.parametrize(
    ("omega", "message"),
    [
        ([], r"omega_rad_s must be a non-empty 1-D array, got shape \(0,\)"),
        ([[1.0, 2.0]], r"omega_rad_s must be a non-empty 1-D array, got shape \(1, 2\)"),
        ([1.0, 0.0], r"omega_rad_s must be finite and > 0, got \[1.0, 0.0\]"),
        ([1.0, math.nan], r"omega_rad_s must be finite and > 0, got \[1.0, nan\]"),
        (["x"], r"omega_rad_s must be an array of real numbers, got \['x'\]"),
    ],
)
def test_bad_envelope_frequencies_raise(omega, message):
    with pytest.raises(VerdictInputError, match=f"^{message}$"):
        mismatch_envelopes(omega)


def test_bad_mismatch_arrays_raise():
    omega = [1.0, 2.0]
    with pytest.raises(VerdictInputError, match=r"^dgain_db must have the shape of omega_rad_s"):
        within_envelopes(omega, [0.0], [0.0, 0.0])
    with pytest.raises(VerdictInputError, match=r"^dphase_deg must be finite, got \[0.0, inf\]$"):
        within_envelopes(omega, [0.0, 0.0], [0.0, math.inf])
    with pytest.raises(VerdictInputError, match=r"^g_loes must be finite and nonzero"):
        mismatch_cost(omega, [1.0, 1.0], [1.0, 0.0])
    with pytest.raises(VerdictInputError, match=r"^g_hos must have the shape of omega_rad_s"):
        mismatch_cost(omega, [1.0], [1.0, 1.0])


# --- every LOES graded ---------------------------------------------------------------------------
@pytest.mark.parametrize(("changes", "reason", "value"), [
    ({"zeta": -0.1}, "unstable", {"zeta": -0.1}),
    ({"omega_rad_s": math.nan, "zeta": math.nan, "a0": -0.5}, "unstable", {"a0": -0.5}),
    ({"inv_t_theta2_rad_s": 0.0}, "non_minimum_phase", {"inv_t_theta2_rad_s": 0.0}),
    ({"inv_t_theta2_rad_s": -0.3, "n_alpha_g_per_rad": None}, "non_minimum_phase",
     {"inv_t_theta2_rad_s": -0.3}),
])
def test_unstable_or_non_minimum_phase_loes_is_worse_than_level_3(changes, reason, value):
    v = verdict(**{**GOOD, "category": "A", **changes})
    assert v.level == 4 and v.reason == reason and dict(v.reason_value) == value
    doc = v.to_dict()
    assert doc["reason"] == reason and doc["reason_value"] == value and doc["level"] == 4
    assert doc["reason_text"] == REASONS[reason]
    assert v.criteria["time_delay"] == 1  # the criteria that can be judged still are


def test_a_stable_minimum_phase_loes_has_no_reason():
    v = verdict(**GOOD, category="A", inv_t_theta2_rad_s=0.5)
    assert v.level == 1 and v.reason is None and dict(v.reason_value) == {}


# --- Category C: Figure 3's class-dependent floors -------------------------------------------
# (class, omega_sp, n/alpha, CAP Level): Classes I, II-C, IV: Level 1 n/alpha >= 2.7, omega_sp
# >= 0.853; Classes II-L, III: Level 1 n/alpha >= 2.0, omega_sp >= 0.7, Level 2 omega_sp >= 0.4
# (MathWorks Aerospace Toolbox transcription of MIL-F-8785C Figure 3).
@pytest.mark.parametrize(("aircraft_class", "omega", "n_alpha", "level"), [
    ("IV", 0.75, 2.2, 2),     # CAP 0.256: in the Level 1 CAP band, below 2.7 g/rad and 0.853 rad/s
    ("III", 0.75, 2.2, 1),    # the same point clears the Class III floors 2.0 g/rad, 0.7 rad/s
    ("II-L", 0.69, 2.2, 2),   # below the 0.7 rad/s floor
    ("II-L", 0.7, 2.0, 1),    # on both floors (inclusive); CAP 0.245
    ("III", 0.45, 1.5, 2),    # CAP 0.135: Level 2 band, omega_sp >= 0.4
    ("II-C", 0.45, 1.5, 4),   # Classes I, II-C, IV: omega_sp under the 0.6 rad/s Level 3 floor
    ("I", 0.65, 1.5, 3),      # CAP 0.28, omega_sp >= 0.6, but n/alpha under Level 2's 1.7
])
def test_category_c_floors_depend_on_the_class(aircraft_class, omega, n_alpha, level):
    got = _level("cap", "C", aircraft_class=aircraft_class, omega_rad_s=omega,
                 n_alpha_g_per_rad=n_alpha)
    assert got == level


def test_categories_a_and_b_need_no_class():
    assert verdict(**GOOD, category="A").aircraft_class is None
    assert verdict(**GOOD, category="B", aircraft_class="III").aircraft_class == "III"


# --- Table IV altitude note: an explicit option, off by default ------------------------------
def test_altitude_note_only_with_the_option_and_above_20000_ft():
    zeta = 0.12  # below Table IV's Level 3 minimum 0.15
    base = {**GOOD, "zeta": zeta, "category": "A"}
    assert verdict(**base, altitude_m=9000.0).criteria["damping"] == 4  # default: not applied
    relaxed = verdict(**base, altitude_m=9000.0, level3_damping_min_above_20000ft=0.10)
    assert relaxed.criteria["damping"] == 3 and relaxed.altitude_note_applied
    low = verdict(**base, altitude_m=ALTITUDE_NOTE_M, level3_damping_min_above_20000ft=0.10)
    assert low.criteria["damping"] == 4 and not low.altitude_note_applied  # not above 20 000 ft
    assert verdict(**base, level3_damping_min_above_20000ft=0.10).criteria["damping"] == 4


@pytest.mark.parametrize("omega", [[1.0, 500.0], [0.005, 1.0]])
def test_envelopes_refuse_frequencies_outside_their_range(omega):
    # ENVELOPE_BAND_RAD_S = 0.01-100 rad/s: the phase bounds wrap above ~300-400 rad/s
    with pytest.raises(VerdictInputError, match=r"^omega_rad_s must be within 0.01-100 rad/s"):
        mismatch_envelopes(omega)
    with pytest.raises(VerdictInputError, match=r"within 0.01-100 rad/s"):
        within_envelopes(omega, [0.0, 0.0], [0.0, 0.0])
    assert set(mismatch_envelopes([0.01, 100.0])) == {"gain_upper_db", "gain_lower_db",
                                                      "phase_upper_deg", "phase_lower_deg"}
