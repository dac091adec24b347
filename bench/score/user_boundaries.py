"""Level boundaries a user supplies: a criterion the bench ships no Levels for.

The first use is MIL-STD-1797A's pitch-attitude bandwidth / phase-delay figure, whose Level
boundaries the bench does not ship (no checkable transcription, :mod:`bench.score.bandwidth`). A
user who owns the standard writes its regions into a TOML file (``--boundaries FILE``;
``[verdict] boundaries = "FILE"`` in a study)::

    source = "MIL-STD-1797A (30 January 1990) Appendix A 4.2.1.2, bandwidth figure, read by ..."
    name = "bandwidth"          # the criterion's name in the verdict (lower case, _ allowed)
    x = "omega_bw_rad_s"        # abscissa: an input the bench computes (INPUT_UNITS)
    y = "tau_p_s"               # ordinate
    x_unit = "rad/s"            # must be the bench's unit of x
    y_unit = "s"

    [[region]]
    category = ["A"]            # or "A"; the categories the region is for
    level = 1                   # Level 1, 2 or 3; Level k's region lies inside Level k+1's
    points = [[2.0, 0.0], [20.0, 0.0], [20.0, 0.12], [2.0, 0.12], [2.0, 0.0]]  # closed polygon

Validation (every problem one line naming the file and field, exit 2 at the command line):
``source`` non-empty; ``x``, ``y`` known inputs with their units; each region's categories
valid, its level 1-3, its points finite pairs forming a closed polygon (last point equal to the
first) of at least three distinct vertices that does not cross itself; per category the Levels
consecutive from 1 and monotone (each Level's region inside the next one's, edges inclusive).

A point gets the best Level whose region contains it (edges inclusive); outside every region it
is Level 4 when the file gives Level 3 for its category, else ``level`` None ("outside the file's
Level N region"). Margins are measured along each axis with the other held
(:func:`bench.score.criteria.scan`); the Levels are labelled with the file's ``source``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from bench.checks import CATEGORIES
from bench.errors import BenchError
from bench.score import criteria as crit

__all__ = ["INPUT_UNITS", "BoundariesError", "UserCriterion", "load", "from_dict"]

# the inputs a user's regions may be drawn over, with the bench's units
INPUT_UNITS = {"omega_bw_rad_s": "rad/s", "tau_p_s": "s", "zeta": "", "omega_rad_s": "rad/s",
               "tau_s": "s", "n_alpha_g_per_rad": "g/rad", "cap": "1/(g s^2)",
               "inv_t_theta2_rad_s": "rad/s"}
_SHIPPED = ("damping", "cap", "time_delay", "omega_t_theta2")


class BoundariesError(BenchError, ValueError):
    """A boundaries file breaks a rule; ``problems`` holds one line per problem."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


@dataclass(frozen=True)
class UserCriterion:
    """A criterion from a user's boundaries file (a :class:`bench.score.criteria.Criterion`)."""

    name: str
    source: str
    x: str
    y: str
    regions: dict  # category -> {level: polygon (tuple of (x, y))}
    path: str = ""
    axis: str = "pitch"

    def level(self, x: float, y: float, category: str) -> int | None:
        levels = self.regions.get(category) or {}
        for level in sorted(levels):
            if _inside((x, y), levels[level]):
                return level
        return crit.WORSE_THAN_LEVEL_3 if 3 in levels else None

    def judge(self, inputs, condition):
        x, y, cat = inputs.get(self.x), inputs.get(self.y), condition.get("category")
        if not (_finite(x) and _finite(y)):
            return None
        if cat not in self.regions:
            return crit.CriterionResult(
                self.name, None, self.source, reason=f"the boundaries file {self.path} gives no "
                f"region for Category {cat}", values={self.x: x, self.y: y})
        level = self.level(x, y, cat)
        polys = list(self.regions[cat].values())
        x_cands = [(c, f"{self.name} region edge at {self.y} = {y:g}", 0.0, False)
                   for c in _crossings(polys, y, axis=1)]
        y_cands = [(c, f"{self.name} region edge at {self.x} = {x:g}", 0.0, False)
                   for c in _crossings(polys, x, axis=0)]
        mx, fx = crit.scan(self.x, x, INPUT_UNITS[self.x],
                           lambda v: self.level(v, y, cat), x_cands)
        my, fy = crit.scan(self.y, y, INPUT_UNITS[self.y],
                           lambda v: self.level(x, v, cat), y_cands)
        top = max(self.regions[cat])
        reason = None if level is not None else f"outside the file's Level {top} region"
        return crit.CriterionResult(self.name, level, self.source, mx, self.x,
                                    INPUT_UNITS[self.x], {self.x: mx, self.y: my},
                                    tuple(fx + fy), None, False, {self.x: x, self.y: y},
                                    reason=reason, note=f"user-supplied boundaries ({self.path})")


def load(path) -> UserCriterion:
    """Read and validate a boundaries file.

    Raises
    ------
    BoundariesError
        One line per problem, each naming the file and the field.
    """
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            raw = tomllib.load(fh)
    except FileNotFoundError:
        raise BoundariesError([f"{path}: no such file"]) from None
    except tomllib.TOMLDecodeError as exc:
        raise BoundariesError([f"{path}: not valid TOML ({exc})"]) from None
    return from_dict(raw, str(path))


def from_dict(raw: dict, where: str = "boundaries") -> UserCriterion:
    """:func:`load` of a parsed file (``where`` names it in messages)."""
    problems: list[str] = []
    src = raw.get("source")
    if not isinstance(src, str) or not src.strip():
        problems.append(f"{where}: source: must be a non-empty string naming the document, "
                        "section and figure the boundaries come from")
    name = raw.get("name", "bandwidth")
    if not (isinstance(name, str) and name.replace("_", "").isalnum() and name.islower()):
        problems.append(f"{where}: name: must be lower case letters, digits and _, got {name!r}")
    elif name in _SHIPPED:
        problems.append(f"{where}: name: {name!r} is a shipped criterion; choose another name")
    axes = {}
    for key in ("x", "y"):
        value, unit = raw.get(key), raw.get(f"{key}_unit")
        if value not in INPUT_UNITS:
            problems.append(f"{where}: {key}: must be one of {', '.join(INPUT_UNITS)}, "
                            f"got {value!r}")
            continue
        if unit != INPUT_UNITS[value]:
            problems.append(f"{where}: {key}_unit: {value} is in {INPUT_UNITS[value]!r}, got "
                            f"{unit!r}")
        axes[key] = value
    if axes.get("x") is not None and axes.get("x") == axes.get("y"):
        problems.append(f"{where}: y: must differ from x, got {axes['y']!r} twice")
    regions: dict[str, dict[int, tuple]] = {}
    given = raw.get("region")
    if not isinstance(given, list) or not given:
        problems.append(f"{where}: region: give at least one [[region]] table")
        given = []
    for i, region in enumerate(given):
        field = f"{where}: region[{i}]"
        if not isinstance(region, dict):
            problems.append(f"{field}: must be a table")
            continue
        cats = region.get("category")
        cats = [cats] if isinstance(cats, str) else cats
        if not (isinstance(cats, list) and cats and all(c in CATEGORIES for c in cats)):
            problems.append(f"{field}.category: must be A, B or C or a list of them, got "
                            f"{region.get('category')!r}")
            cats = []
        level = region.get("level")
        if level not in (1, 2, 3) or isinstance(level, bool):
            problems.append(f"{field}.level: must be 1, 2 or 3, got {level!r}")
            continue
        poly, poly_problems = _polygon(region.get("points"), f"{field}.points")
        problems += poly_problems
        if poly is None:
            continue
        for c in cats:
            if level in regions.setdefault(c, {}):
                problems.append(f"{field}: Category {c} Level {level} is given twice")
            regions[c][level] = poly
    for c, levels in regions.items():
        wanted = list(range(1, max(levels) + 1))
        if sorted(levels) != wanted:
            problems.append(f"{where}: region: Category {c} Levels must run 1..{max(levels)} "
                            f"without a gap, got {sorted(levels)}")
            continue
        for lv in wanted[:-1]:
            outside = [p for p in levels[lv] if not _inside(p, levels[lv + 1])]
            if outside:
                problems.append(f"{where}: region: Category {c} Level {lv} is not inside Level "
                                f"{lv + 1} (not monotone): point {list(outside[0])} lies outside")
    if problems:
        raise BoundariesError(problems)
    return UserCriterion(name, src.strip(), axes["x"], axes["y"], regions, where)


def _polygon(points, field: str) -> tuple[tuple | None, list[str]]:
    if not isinstance(points, list) or not all(
            isinstance(p, list) and len(p) == 2 and all(_finite(v) for v in p) for p in points):
        return None, [f"{field}: must be a list of [x, y] pairs of finite numbers"]
    pts = [(float(a), float(b)) for a, b in points]
    problems = []
    if len(pts) < 2 or pts[0] != pts[-1]:
        problems.append(f"{field}: the region is not closed: the last point "
                        f"{list(pts[-1]) if pts else None} must equal the first "
                        f"{list(pts[0]) if pts else None}")
        return None, problems
    ring = pts[:-1]
    if len(set(ring)) < 3:
        return None, [f"{field}: needs at least 3 distinct vertices, got {len(set(ring))}"]
    if _self_crossing(ring):
        return None, [f"{field}: the polygon crosses itself"]
    return tuple(ring), []


def _edges(ring):
    return [(ring[i], ring[(i + 1) % len(ring)]) for i in range(len(ring))]


def _on_segment(p, a, b) -> bool:
    cross = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
    scale = max(1.0, abs(b[0] - a[0]) + abs(b[1] - a[1]))
    return (abs(cross) <= 1e-12 * scale * scale
            and min(a[0], b[0]) - 1e-12 <= p[0] <= max(a[0], b[0]) + 1e-12
            and min(a[1], b[1]) - 1e-12 <= p[1] <= max(a[1], b[1]) + 1e-12)


def _inside(p, ring) -> bool:
    """Point in polygon, edges inclusive (ray casting)."""
    if any(_on_segment(p, a, b) for a, b in _edges(ring)):
        return True
    x, y = p
    inside = False
    for (x1, y1), (x2, y2) in _edges(ring):
        if (y1 > y) != (y2 > y):
            xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if xc > x:
                inside = not inside
    return inside


def _self_crossing(ring) -> bool:
    edges = _edges(ring)
    n = len(edges)
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue  # neighbours share a vertex
            if _proper_cross(*edges[i], *edges[j]):
                return True
    return False


def _proper_cross(a, b, c, d) -> bool:
    def orient(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    return o1 * o2 < 0 and o3 * o4 < 0


def _crossings(polys, value: float, axis: int) -> list[float]:
    """Where the line ``coordinate[axis] = value`` meets the polygons' edges (the other
    coordinate)."""
    out = []
    other = 1 - axis
    for ring in polys:
        for a, b in _edges(ring):
            lo, hi = sorted((a[axis], b[axis]))
            if lo <= value <= hi and a[axis] != b[axis]:
                t = (value - a[axis]) / (b[axis] - a[axis])
                out.append(a[other] + t * (b[other] - a[other]))
            elif a[axis] == b[axis] == value:
                out += [a[other], b[other]]
    return out


def _finite(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
