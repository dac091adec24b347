"""When a manoeuvre has said enough: the stop rule of a streaming identification.

"Enough" when, at an update,

1. every chosen quantity's standard error is at or below its target;
2. with a flight condition (a category), the overall Level at the estimate has at least the
   probability ``level_probability`` (:func:`bench.score.level_uncertainty.level_probabilities`);
3. the estimate has been stable: over the last ``stable_updates`` updates every chosen quantity
   stayed within ``stable_se`` times its latest standard error, or within its target where that
   is larger (max minus min: a noise-free record's tiny standard errors do not ask the estimate
   to stand still to rounding while the record grows).

Default targets come from the flying-qualities boundaries (:func:`default_targets`): the 95 %
interval of each of zeta, omega_sp and tau no wider than the narrowest band between two adjacent
Level boundaries of that quantity in the category, so the interval can reach across at most one
boundary; the Level itself is then known at the stated probability by rule 2.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from bench import loes
from bench.errors import BenchError
from bench.score import boundaries as bd
from bench.score.stats import STAT_KEYS

__all__ = ["StopRule", "Decision", "default_targets", "parse_target", "Z95", "QUANTITIES",
           "LEVEL_PROBABILITY", "STABLE_UPDATES", "STABLE_SE"]

Z95 = 1.959963984540054   # two-sided 95 % normal quantile
LEVEL_PROBABILITY = 0.95
STABLE_UPDATES = 4        # 2 s at the default update interval of 0.5 s
STABLE_SE = 1.0
QUANTITIES = (*STAT_KEYS, *(p for p in loes.PARAMS if p not in STAT_KEYS))


def _narrowest_gap(values) -> float:
    edges = sorted({v for v in values if math.isfinite(v) and v > 0})
    return min(b - a for a, b in zip(edges, edges[1:], strict=False))


def default_targets(category: str = "A") -> dict[str, tuple[float, bool]]:
    """Standard-error targets ``{quantity: (target, relative)}`` from the Level boundaries of
    ``category`` (module docstring): zeta from MIL-F-8785C Table IV, tau from 3.5.3 (Table
    XIV), omega_sp from the CAP lines of Figures 1-3 (``CAP ~ omega^2``: a CAP ratio ``r`` is a
    band of ``ln(r) / 2`` in ``ln omega``, so the target is relative to omega).

    Examples
    --------
    >>> t = default_targets("A")
    >>> round(t["zeta"][0], 4), round(t["tau_s"][0], 4), t["omega_rad_s"][1]
    (0.0255, 0.0128, True)
    """
    zeta = [v.value for lim in bd.DAMPING[category].values() for v in lim]
    tau = [v.value for v in bd.TIME_DELAY_MAX.values()]
    caps = sorted({row[k].value for row in bd.CAP[category].values()
                   for k in ("cap_min", "cap_max")} - {0.0, math.inf})
    log_band = min(math.log(b / a) for a, b in zip(caps, caps[1:], strict=False)) / 2.0
    width = 2.0 * Z95
    return {"zeta": (_narrowest_gap(zeta) / width, False),
            "omega_rad_s": (log_band / width, True),
            "tau_s": (_narrowest_gap(tau) / width, False)}


def parse_target(text: str) -> tuple[str, float, bool]:
    """``QTY=SE`` or ``QTY=PCT%`` (relative to the estimate) -> ``(quantity, target,
    relative)``; :class:`BenchError` naming the rule otherwise."""
    name, sep, value = text.partition("=")
    if not sep or name not in QUANTITIES:
        raise BenchError(f"--target {text}: give QTY=SE or QTY=PCT% with QTY one of "
                         f"{', '.join(QUANTITIES)}")
    relative = value.endswith("%")
    try:
        number = float(value[:-1] if relative else value)
    except ValueError:
        number = math.nan
    if not (math.isfinite(number) and number > 0):
        raise BenchError(f"--target {text}: the target must be a positive number, got {value!r}")
    return name, number / 100.0 if relative else number, relative


@dataclass
class Decision:
    """One update's verdict of the stop rule."""

    enough: bool
    reason: str


@dataclass
class StopRule:
    """The stop rule (module docstring); :meth:`judge` once per update, in order."""

    targets: dict[str, tuple[float, bool]] = field(default_factory=default_targets)
    level_probability: float | None = None
    stable_updates: int = STABLE_UPDATES
    stable_se: float = STABLE_SE

    def __post_init__(self):
        self._history = deque(maxlen=self.stable_updates)

    def target_of(self, name: str, estimate: dict) -> float:
        """The absolute standard-error target of ``name`` at ``estimate``."""
        target, relative = self.targets[name]
        return target * abs(estimate[name]) if relative else target

    def judge(self, estimate: dict | None, std_error: dict | None,
              level: int | None = None, probability: float | None = None) -> Decision:
        """Whether the update with ``estimate`` and ``std_error`` (by name) is enough, and why
        (or why not) in one line; ``probability`` is that of the ``level`` at the estimate."""
        if estimate is None:
            self._history.clear()
            return Decision(False, "no estimate yet")
        values = {k: estimate.get(k) for k in self.targets}
        missing = [k for k, v in values.items()
                   if not _finite(v) or not _finite(std_error.get(k))]
        if missing:
            self._history.clear()
            return Decision(False, f"no finite {', '.join(missing)} or its standard error")
        self._history.append(values)
        over = [f"se {k} {std_error[k]:.3g} > {self.target_of(k, estimate):.3g}"
                for k in self.targets if std_error[k] > self.target_of(k, estimate)]
        if over:
            return Decision(False, "; ".join(over))
        if self.level_probability is not None:
            if level is None or probability is None:
                return Decision(False, "no Level at the estimate")
            if probability < self.level_probability:
                return Decision(False, f"Level {level} at probability {probability:.2f} < "
                                       f"{self.level_probability:.2f}")
        if len(self._history) < self.stable_updates:
            return Decision(False, f"stable over {len(self._history)} of "
                                   f"{self.stable_updates} updates")
        moved = [k for k in self.targets
                 if (max(h[k] for h in self._history) - min(h[k] for h in self._history))
                 > max(self.stable_se * std_error[k], self.target_of(k, estimate))]
        if moved:
            return Decision(False, f"not stable over the last {self.stable_updates} updates: "
                                   f"{', '.join(moved)} moved by more than "
                                   f"{self.stable_se:g} se (or its target)")
        said = ", ".join(f"se {k} {std_error[k]:.3g} <= {self.target_of(k, estimate):.3g}"
                         for k in self.targets)
        level_text = ("" if self.level_probability is None else
                      f"; Level {level} at probability {probability:.2f} >= "
                      f"{self.level_probability:.2f}")
        return Decision(True, f"{said}{level_text}; stable over the last "
                              f"{self.stable_updates} updates")


def _finite(x) -> bool:
    return x is not None and math.isfinite(x)
