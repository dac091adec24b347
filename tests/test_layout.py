"""Package layout: every module imports only from its own stage of the chain or an earlier one,
only the front end imports the executor, and no module shadows a standard-library name.

The checks are functions of a folder, so the last tests run them on a small package built to
break each rule and see them fail.
"""

from __future__ import annotations

import ast
import dataclasses
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT

# The chain scenario -> plant + input + noise -> record -> identifier -> estimate -> score ->
# store -> report, as import layers in order. A name covers its submodules unless a longer
# name is listed; "bench" itself covers only the package's own __init__.
STAGES = {
    # shared by every stage: the exception family, JSON writing, the LOES model and its rules,
    # the shared validation helpers, the entry-point registries
    "core": ("bench", "bench.errors", "bench.jsonio", "bench.loes", "bench.forms", "bench.checks",
             "bench.registry"),
    "scenario": ("bench.scenario",),
    # what a record is made of, and the record: plants, inputs, noise and sensors, turbulence,
    # the pilot in the loop, record reading (CSV, .mat, HDF5, ULog: bench.records), how far a
    # record is from rest at its end (bench.rest); the FMU
    # builder belongs to the FMU plant it builds (it imports only bench.errors)
    "signals": ("bench.plants", "bench.inputs", "bench.noise", "bench.turbulence", "bench.pilot",
                "bench.record", "bench.records", "bench.rest", "bench.tools.fmu_build"),
    "identify": ("bench.identify",),
    "score": ("bench.score",),
    "study": ("bench.study",),
    "report": ("bench.report",),
    # what a user runs: the command line, the design tools, the developer tools
    "front": ("bench.design", "bench.cli", "bench.__main__", "bench.tools", "bench.stream"),
}

# Imports from a later stage that the design asks for, each with its reason. An entry no
# module needs any more is an error too: delete it.
BACK_IMPORTS = {
    ("bench.scenario", "bench.identify"):
        "[identify] is validated against the registered identifiers",
    ("bench.scenario", "bench.identify.base"):
        "[identify] is validated against the identifiers' settings and their ranges",
    ("bench.scenario", "bench.inputs"):
        "[input] is validated against the input kinds",
    ("bench.scenario", "bench.plants"):
        "[plant] is validated by its kind's own rules",
    ("bench.scenario", "bench.turbulence"):
        "[turbulence] severity is validated against the turbulence model's severities",
    ("bench.scenario", "bench.noise"):
        "[noise] and [noise.input] are validated against the sensors' declared keys",
    ("bench.scenario", "bench.pilot"):
        "[pilot] is validated against the pilot's declared keys",
    ("bench.scenario", "bench.identify.reference"):
        "[identify] reference is declared by the excitation-referenced identification",
    ("bench.scenario", "bench.score.user_boundaries"):
        "[verdict] boundaries is validated by the boundaries file's own rules",
}

# The executor (process pool, Dask) runs studies; statistics, results and reports come from
# bench.score.stats, bench.study.results and the store, so only what a user runs imports it.
EXECUTOR = "bench.study.harness"


def modules(package_dir: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every module of the package at ``package_dir``."""
    out = {}
    for path in sorted(package_dir.rglob("*.py")):
        parts = path.relative_to(package_dir.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def imports(name: str, path: Path, known) -> set[str]:
    """The package's modules that module ``name`` imports anywhere (functions included)."""
    package = name.split(".")[0]
    here = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = here.split(".")[:len(here.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                found.add(sub if sub in known else base)
    return {m for m in found if m == package or m.startswith(package + ".")}


def stage_of(name: str, stages: dict) -> str | None:
    """The stage whose longest listed name covers module ``name`` (None if none does)."""
    best, best_len = None, -1
    for stage, names in stages.items():
        for listed in names:
            covers = name == listed or ("." in listed and name.startswith(listed + "."))
            if covers and len(listed) > best_len:
                best, best_len = stage, len(listed)
    return best


def layout_problems(package_dir: Path, stages: dict, allowed: dict, executor: str,
                    front: str) -> list[str]:
    """Every breach of the stage order, the executor rule and stage coverage, one line each."""
    order = {stage: i for i, stage in enumerate(stages)}
    known = modules(package_dir)
    problems, used = [], set()
    for name, path in known.items():
        stage = stage_of(name, stages)
        if stage is None:
            problems.append(f"{name}: in no stage of the table; place it")
            continue
        for target in sorted(imports(name, path, known)):
            target_stage = stage_of(target, stages)
            if target_stage is None:
                continue  # reported as a module of its own
            if order[target_stage] > order[stage]:
                if (name, target) in allowed:
                    used.add((name, target))
                else:
                    problems.append(f"{name} ({stage}) imports {target} ({target_stage}), a "
                                    "later stage")
            if target == executor and stage != front:
                problems.append(f"{name} ({stage}) imports the executor {executor}")
    problems += [f"{a} -> {b}: allowed back-import no module makes any more; delete it"
                 for a, b in sorted(set(allowed) - used)]
    return problems


def shadowing(root: Path, folders=("bench", "tests")) -> list[str]:
    """Modules and packages under ``root/folders`` named like a standard-library module."""
    out = []
    for folder in folders:
        for path in sorted((root / folder).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            out += [f"{path.relative_to(root)}: {p!r} is a standard-library module name"
                    for p in parts if p in sys.stdlib_module_names]
    return sorted(set(out))


def test_every_module_imports_only_its_own_or_an_earlier_stage():
    problems = layout_problems(ROOT / "bench", STAGES, BACK_IMPORTS, EXECUTOR, "front")
    assert not problems, "\n".join(problems)


def test_no_module_shadows_the_standard_library():
    problems = shadowing(ROOT)
    assert not problems, "\n".join(problems)


def test_stage_table_names_existing_modules():
    known = modules(ROOT / "bench")
    missing = [n for names in STAGES.values() for n in names if n not in known]
    assert not missing, missing
    assert stage_of(EXECUTOR, STAGES) == "study" and EXECUTOR in known


def _key_tuples(path: Path, keys) -> list[int]:
    """Lines of ``path`` with a literal tuple, list or set naming three or more of ``keys``."""
    lines = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Tuple | ast.List | ast.Set):
            names = {e.value for e in node.elts if isinstance(e, ast.Constant)}
            if len(names & set(keys)) >= 3:
                lines.append(node.lineno)
    return lines


def test_scored_quantities_have_one_owner():
    from bench import forms
    from bench.report.labels import QUANTITIES

    q_keys = forms.get("q").scored_names
    assert q_keys == ("zeta", "omega_rad_s", "tau_s", "inv_t_theta2_rad_s")
    for form in forms.FORMS.values():  # every scored quantity has its one report label
        assert all(QUANTITIES[q.name] == dataclasses.replace(q, crlb=QUANTITIES[q.name].crlb)
                   for q in form.scored), form.name
    owners = (ROOT / "bench" / "loes.py", ROOT / "bench" / "forms.py")
    copies = [f"{path.relative_to(ROOT)}:{line}" for path in sorted((ROOT / "bench").rglob("*.py"))
              if path not in owners for line in _key_tuples(path, q_keys)]
    assert not copies, f"loop over the form's quantities (bench.forms.Form.scored): {copies}"
    assert _key_tuples(ROOT / "bench" / "forms.py", q_keys)  # the check sees a literal


# --- the checks themselves fail where they should ----------------------------------------------

def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = tmp_path / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return tmp_path / "pkg"


_TOY_STAGES = {"core": ("pkg", "pkg.base"), "study": ("pkg.study",), "report": ("pkg.report",),
               "front": ("pkg.cli",)}


def test_layout_check_catches_back_imports_and_the_executor(tmp_path):
    pkg = _package(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/base.py": "def f():\n    from pkg.report import page\n",  # late, inside a function
        "pkg/study/__init__.py": "",
        "pkg/study/run.py": "from . import stats\n",
        "pkg/study/stats.py": "from ..base import f\n",
        "pkg/report/__init__.py": "",
        "pkg/report/page.py": "from pkg.study import run\nimport pkg.study.stats\n",
        "pkg/cli.py": "from pkg.study.run import *\nfrom pkg import report\n",
        "pkg/extra.py": "",
    })
    problems = layout_problems(pkg, _TOY_STAGES, {("pkg.study.stats", "pkg.cli"): "stale"},
                               "pkg.study.run", "front")
    assert problems == [
        "pkg.base (core) imports pkg.report.page (report), a later stage",
        "pkg.extra: in no stage of the table; place it",
        "pkg.report.page (report) imports the executor pkg.study.run",
        "pkg.study.stats -> pkg.cli: allowed back-import no module makes any more; delete it",
    ]
    known = modules(pkg)
    assert imports("pkg.study.stats", known["pkg.study.stats"], known) == {"pkg.base"}
    assert imports("pkg.study.run", known["pkg.study.run"], known) == {"pkg.study.stats"}


@pytest.mark.parametrize("rel", ["bench/report/html.py", "bench/io/__init__.py",
                                 "tests/statistics.py"])
def test_shadowing_check_catches_standard_library_names(tmp_path, rel):
    _package(tmp_path, {"bench/__init__.py": "", "bench/report/stats.py": "", rel: ""})
    found = shadowing(tmp_path)
    assert len(found) == 1 and found[0].startswith(rel.replace("/__init__.py", "/"))
