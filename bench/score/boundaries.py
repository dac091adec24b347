"""The flying-qualities boundaries the bench ships, as data with their sources.

Every number a shipped criterion applies is a :class:`Value` here, carrying the document, edition,
section and table or figure it is printed in (:class:`Source`); a value read off a drawn curve
(``drawn``) carries its reading uncertainty and the independent readings it was checked against.
:mod:`bench.score.verdict`, :mod:`bench.score.lateral` and :mod:`bench.score.criteria` take their
limits from these tables only.

Where the numbers come from. MIL-STD-1797A (30 January 1990, reinstated by Notice 3, 2004) states
the short-term pitch requirement (4.2.1.2) in equivalent-system parameters; the numbers the bench
applies are those MIL-F-8785C (5 November 1980) prints, and each Level is labelled by 8785C's
paragraph, table or figure. Where MIL-STD-1797A (as transcribed by C. Regan's MIL-STD-1797A
MATLAB criteria, 2006) differs, ``mil_std_1797a`` says how.

Reading uncertainty of a drawn value: the largest distance from the value used to an independent
reading of the same line, and at least the stated resolution (0.01) of the page-image reading in
tFqRulesR2.m; a drawn value with a single reading has ``reading_uncertainty`` None (unknown,
reported as such).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Source", "Value", "MIL_F_8785C", "DAMPING_SOURCE", "CAP_SOURCE", "DELAY_SOURCE",
           "OMEGA_T_THETA2_SOURCE", "DAMPING", "CAP", "TIME_DELAY_MAX", "OMEGA_T_THETA2_MIN",
           "ROLL_SPIRAL_SOURCE", "ROLL_SPIRAL_MIN", "LATERAL_SOURCES", "FLIGHT_PHASES",
           "all_values"]

MIL_F_8785C = "MIL-F-8785C"
_EDITION_8785C = "5 November 1980"


@dataclass(frozen=True)
class Source:
    """Where a criterion's numbers are printed.

    Attributes
    ----------
    document, edition, section : str
        E.g. ``"MIL-F-8785C"``, ``"5 November 1980"``, ``"3.2.2.1.2"``.
    figure_or_table : str
        ``"Table IV"``, ``"Figure 3"``; empty where the paragraph's text holds the numbers.
    note : str
        What a reader must know (how 1797A uses it, disagreeing sources).
    """

    document: str
    edition: str
    section: str
    figure_or_table: str = ""
    note: str = ""

    def text(self) -> str:
        """``"MIL-F-8785C (5 November 1980) 3.2.2.1.2, Table IV"``."""
        where = f"{self.section}, {self.figure_or_table}" if self.figure_or_table else self.section
        return f"{self.document} ({self.edition}) {where}"


@dataclass(frozen=True)
class Value:
    """One boundary value as printed (or read off a drawn curve).

    Attributes
    ----------
    value : float
        The boundary in ``unit``.
    unit : str
        Its unit (``""`` for a ratio).
    drawn : bool
        A reading of a drawn curve rather than a printed number.
    reading_uncertainty : float or None
        +- in ``unit`` for a drawn value (0 for a printed number; None: one reading only).
    readings : tuple of (str, float)
        Independent readings or transcriptions it was checked against (name, value).
    mil_std_1797a : str
        Where MIL-STD-1797A (as transcribed) differs; empty where it does not or is unknown.
    """

    value: float
    unit: str
    drawn: bool = False
    reading_uncertainty: float | None = 0.0
    readings: tuple[tuple[str, float], ...] = ()
    mil_std_1797a: str = ""


# --- readings used as cross-checks (named once) ----------------------------------------------
_AVL = "TLmaK0/avl-editor docs/mil-f-8785c.md"
_TFQ = "tFqRulesR2.m page-image table"
_MW = "MathWorks Aerospace Toolbox MIL8785C ShortPeriod bounds"
_REGAN_CAP = "C. Regan, MIL-STD-1797A CapCrit.m (2006)"


def _printed(value: float, unit: str, *readings: tuple[str, float], differs: str = "") -> Value:
    return Value(value, unit, readings=tuple(readings), mil_std_1797a=differs)


def _drawn(value: float, unit: str, *readings: tuple[str, float]) -> Value:
    if len(readings) < 2:
        return Value(value, unit, drawn=True, reading_uncertainty=None, readings=tuple(readings))
    spread = max(abs(value - r) for _, r in readings)
    return Value(value, unit, drawn=True, reading_uncertainty=max(0.01, spread),
                 readings=tuple(readings))


# --- Short-period damping: MIL-F-8785C 3.2.2.1.2, Table IV (p. 13) ----------------------------
DAMPING_SOURCE = Source(
    MIL_F_8785C, _EDITION_8785C, "3.2.2.1.2", "Table IV",
    "short-period damping ratio limits, used by MIL-STD-1797A 4.2.1.2 for zeta_sp; the Table IV "
    "footnote (Level 3 minimum reducible above 20 000 ft with the procuring activity's "
    "approval) is applied only as an explicit option")
_INF = Value(math.inf, "")
DAMPING: dict[str, dict[int, tuple[Value, Value]]] = {
    "A": {1: (_printed(0.35, "", (_AVL, 0.35), (_TFQ, 0.35)),
              _printed(1.30, "", (_AVL, 1.30), (_TFQ, 1.30))),
          2: (_printed(0.25, "", (_AVL, 0.25), (_TFQ, 0.25)),
              _printed(2.00, "", (_AVL, 2.00), (_TFQ, 2.00))),
          3: (_printed(0.15, "", (_AVL, 0.15), (_TFQ, 0.15)), _INF)},
    "B": {1: (_printed(0.30, "", (_AVL, 0.30), (_TFQ, 0.30)),
              _printed(2.00, "", (_AVL, 2.00), (_TFQ, 2.00))),
          2: (_printed(0.20, "", (_AVL, 0.20), (_TFQ, 0.20)),
              _printed(2.00, "", (_AVL, 2.00), (_TFQ, 2.00))),
          3: (_printed(0.15, "", (_AVL, 0.15), (_TFQ, 0.15),
                       differs=f"{_REGAN_CAP}: Category B Level 3 minimum 0.10 (marked 'TODO: "
                               "check')"), _INF)},
    "C": {1: (_printed(0.35, "", (_AVL, 0.35), (_TFQ, 0.35)),
              _printed(1.30, "", (_AVL, 1.30), (_TFQ, 1.30))),
          2: (_printed(0.25, "", (_AVL, 0.25), (_TFQ, 0.25)),
              _printed(2.00, "", (_AVL, 2.00), (_TFQ, 2.00))),
          3: (_printed(0.15, "", (_AVL, 0.15), (_TFQ, 0.15)), _INF)},
}

# --- CAP / omega_sp: MIL-F-8785C 3.2.2.1.1, Figures 1-3 (pp. 14-16) ---------------------------
# Per table and Level: cap_min, cap_max (the printed labels of the constant-CAP lines, 1/(g s^2)),
# omega_min_rad_s and n_alpha_min_g_per_rad (drawn floors, or a note's printed number).
CAP_SOURCE = {
    "A": Source(MIL_F_8785C, _EDITION_8785C, "3.2.2.1.1", "Figure 1",
                "short-period frequency requirements, Category A; the boundaries MIL-STD-1797A "
                "4.2.1.2 keeps for the equivalent omega_sp"),
    "B": Source(MIL_F_8785C, _EDITION_8785C, "3.2.2.1.1", "Figure 2",
                "short-period frequency requirements, Category B (no floors drawn)"),
    "C": Source(MIL_F_8785C, _EDITION_8785C, "3.2.2.1.1", "Figure 3",
                "short-period frequency requirements, Category C, Classes I, II-C, IV"),
    "C-large": Source(MIL_F_8785C, _EDITION_8785C, "3.2.2.1.1", "Figure 3",
                      "short-period frequency requirements, Category C, Classes II-L, III (the "
                      "figure's second set of floors)"),
}
_ZERO = Value(0.0, "")
_C_L2_CAP = _printed(0.096, "1/(g s^2)", (_TFQ, 0.096),
                     differs=f"{_REGAN_CAP} and its MIL-STD-1797A figure: Category C Level 2 "
                             f"CAP >= 0.05 ({_AVL} reads 0.036)")


def _cap_row(cap_min, cap_max, omega_min=_ZERO, n_alpha_min=_ZERO) -> dict[str, Value]:
    return {"cap_min": cap_min, "cap_max": cap_max, "omega_min_rad_s": omega_min,
            "n_alpha_min_g_per_rad": n_alpha_min}


_CAP_HI = _printed(3.6, "1/(g s^2)", (_TFQ, 3.6), (_MW, 3.6))
_CAP_HI2 = _printed(10.0, "1/(g s^2)", (_TFQ, 10.0), (_MW, 10.0))
CAP: dict[str, dict[int, dict[str, Value]]] = {
    "A": {1: _cap_row(_printed(0.28, "1/(g s^2)", (_TFQ, 0.28)), _CAP_HI,
                      _drawn(1.0, "rad/s", (_TFQ, 1.0), (_MW, 1.0))),
          2: _cap_row(_printed(0.16, "1/(g s^2)", (_TFQ, 0.16)), _CAP_HI2,
                      _drawn(0.6, "rad/s", (_TFQ, 0.6), (_MW, 0.6))),
          3: _cap_row(_printed(0.16, "1/(g s^2)", (_TFQ, 0.16)), _INF)},
    "B": {1: _cap_row(_printed(0.085, "1/(g s^2)", (_TFQ, 0.085)), _CAP_HI),
          2: _cap_row(_printed(0.038, "1/(g s^2)", (_TFQ, 0.038)), _CAP_HI2),
          3: _cap_row(_printed(0.038, "1/(g s^2)", (_TFQ, 0.038)), _INF)},
    # Level 2 has no omega_sp floor of its own: Figure 3's note "omega_sp shall always exceed
    # 0.6 rad/s" is the Level 3 requirement (issue #26 review of the page images; the MathWorks
    # Level 2 polygon reaches omega_sp 0.4 rad/s at its n/alpha 1.67 corner, below 0.6).
    "C": {1: _cap_row(_printed(0.16, "1/(g s^2)", (_TFQ, 0.16)), _CAP_HI,
                      _drawn(0.853, "rad/s", (_TFQ, 0.853), (_MW, 0.88)),
                      _drawn(2.7, "g/rad", (_TFQ, 2.7), (_MW, 2.7))),
          2: _cap_row(_C_L2_CAP, _CAP_HI2, _ZERO,
                      _drawn(1.7, "g/rad", (_TFQ, 1.7), (_MW, 1.67))),
          3: _cap_row(_C_L2_CAP, _INF, _printed(0.6, "rad/s", (_TFQ, 0.6)))},
    # Classes II-L, III: the MathWorks transcription only (one reading: uncertainty unknown);
    # the Level 2 n/alpha floor of 1.0 g/rad is the figure's left edge (issue #26 review).
    "C-large": {1: _cap_row(_printed(0.16, "1/(g s^2)", (_TFQ, 0.16)), _CAP_HI,
                            _drawn(0.7, "rad/s", (_MW, 0.7)), _drawn(2.0, "g/rad", (_MW, 2.0))),
                2: _cap_row(_C_L2_CAP, _CAP_HI2, _drawn(0.4, "rad/s", (_MW, 0.4)),
                            _drawn(1.0, "g/rad", (_MW, 1.0))),
                3: _cap_row(_C_L2_CAP, _INF)},
}

# --- Equivalent time delay: MIL-F-8785C 3.5.3 (allowable airplane response delay) -------------
DELAY_SOURCE = Source(MIL_F_8785C, _EDITION_8785C, "3.5.3", "Table XIV",
                      "allowable airplane response delay, applied by MIL-STD-1797A 4.2.1.2 to the "
                      "pitch LOES's tau_e and by 4.5.1.5 to the roll LOES's tau_p")
TIME_DELAY_MAX: dict[int, Value] = {1: _printed(0.10, "s", (_AVL, 0.10)),
                                    2: _printed(0.20, "s", (_AVL, 0.20)),
                                    3: _printed(0.25, "s", (_AVL, 0.25))}

# --- omega_sp T_theta2: MIL-STD-1797A Appendix A, 4.2.1.2 (not in MIL-F-8785C) -----------------
OMEGA_T_THETA2_SOURCE = Source(
    "MIL-STD-1797A", "30 January 1990", "Appendix A 4.2.1.2", "omega_sp T_theta2 vs zeta_sp figure",
    "numbers as transcribed by C. Regan, PitchRespCrit.m (2006, marked 'TODO: check these "
    "values'); SIDPAC milstd.m has Level 1 1.85 / Level 2 1.0 instead: the sources disagree, so "
    "this Level is reported beside the verdict and not folded into the overall Level")
_REGAN_PR = "C. Regan, PitchRespCrit.m (2006)"
# Level minimum of omega_sp T_theta2 per category (Regan's lower polygon edges); Category C
# Level 2's edge rises from 0.7 at zeta 0.4 to 1.1 at zeta 0.25 (kept as that line).
OMEGA_T_THETA2_MIN: dict[str, dict[int, Value]] = {
    "A": {1: _printed(1.5, "", (_REGAN_PR, 1.5),
                      differs="SIDPAC milstd.m: Level 1 minimum 1.85 (the sources disagree)"),
          2: _printed(1.0, "", (_REGAN_PR, 1.0), ("SIDPAC milstd.m", 1.0)),
          3: _printed(0.1, "", (_REGAN_PR, 0.1))},
    "B": {1: _printed(1.0, "", (_REGAN_PR, 1.0)), 2: _printed(0.6, "", (_REGAN_PR, 0.6)),
          3: _printed(0.1, "", (_REGAN_PR, 0.1))},
    "C": {1: _printed(1.25, "", (_REGAN_PR, 1.25)), 2: _printed(0.7, "", (_REGAN_PR, 0.7)),
          3: _printed(0.1, "", (_REGAN_PR, 0.1))},
}
OMEGA_T_THETA2_C2_EDGE = ((0.4, 0.7), (0.25, 1.1))  # (zeta, omega_sp T_theta2), Regan, Cat. C L2

# --- Lateral-directional: MIL-F-8785C 3.3.1 (the tables are in bench.score.lateral) -----------
LATERAL_SOURCES = {
    "roll_mode": Source(MIL_F_8785C, _EDITION_8785C, "3.3.1.2", "Table VII",
                        "maximum roll-mode time constant; MIL-STD-1797A 4.5.1.1"),
    "roll_time_delay": Source(MIL_F_8785C, _EDITION_8785C, "3.5.3", "Table XIV",
                              "allowable response delay; MIL-STD-1797A 4.5.1.5 (roll time "
                              "delay; 4.5.1.3 is the coupled roll-spiral oscillation)"),
    "dutch_roll_damping": Source(MIL_F_8785C, _EDITION_8785C, "3.3.1.1", "Table VI",
                                 "minimum Dutch roll damping; MIL-STD-1797A 4.6.1.1"),
    "dutch_roll_frequency": Source(MIL_F_8785C, _EDITION_8785C, "3.3.1.1", "Table VI",
                                   "minimum Dutch roll frequency; MIL-STD-1797A 4.6.1.1"),
    "dutch_roll_zeta_omega": Source(MIL_F_8785C, _EDITION_8785C, "3.3.1.1", "Table VI",
                                    "minimum zeta_d omega_d; MIL-STD-1797A 4.6.1.1"),
    "spiral": Source(MIL_F_8785C, _EDITION_8785C, "3.3.1.3", "Table VIII",
                     "minimum spiral time to double amplitude; MIL-STD-1797A 4.5.1.2"),
    "roll_spiral": Source(MIL_F_8785C, _EDITION_8785C, "3.3.1.4", "",
                          "coupled roll-spiral oscillation: minimum zeta_RS omega_RS; "
                          "MIL-STD-1797A 4.5.1.3"),
}
ROLL_SPIRAL_SOURCE = LATERAL_SOURCES["roll_spiral"]
# MIL-F-8785C 3.3.1.4: zeta_RS omega_RS at least 0.5 / 0.3 / 0.15 rad/s for Levels 1 / 2 / 3
ROLL_SPIRAL_MIN: dict[int, Value] = {1: _printed(0.5, "rad/s"), 2: _printed(0.3, "rad/s"),
                                     3: _printed(0.15, "rad/s")}

# --- Flight phases per category: MIL-F-8785C 1.5 (MIL-STD-1797A 1.3.3) -------------------------
FLIGHT_PHASES = {
    "A": ("CO", "GA", "WD", "AR", "RC", "RR", "TF", "AS", "FF"),
    "B": ("CL", "CR", "LO", "RT", "D", "ED", "DE", "AD"),
    "C": ("TO", "CT", "PA", "WO", "L"),
}


def all_values() -> list[tuple[str, Source, Value]]:
    """Every shipped boundary value with its place and source (for the transcription test)."""
    out: list[tuple[str, Source, Value]] = []
    for cat, rows in DAMPING.items():
        for lv, (low, high) in rows.items():
            out += [(f"damping {cat} L{lv} min", DAMPING_SOURCE, low),
                    (f"damping {cat} L{lv} max", DAMPING_SOURCE, high)]
    for table, rows in CAP.items():
        for lv, row in rows.items():
            out += [(f"cap {table} L{lv} {k}", CAP_SOURCE[table], v) for k, v in row.items()]
    out += [(f"time_delay L{lv}", DELAY_SOURCE, v) for lv, v in TIME_DELAY_MAX.items()]
    for cat, rows in OMEGA_T_THETA2_MIN.items():
        out += [(f"omega_t_theta2 {cat} L{lv}", OMEGA_T_THETA2_SOURCE, v)
                for lv, v in rows.items()]
    out += [(f"roll_spiral L{lv}", ROLL_SPIRAL_SOURCE, v) for lv, v in ROLL_SPIRAL_MIN.items()]
    return out
