"""The documentation: Sphinx builds it with warnings as errors, and every example command of the
README and of ``docs/`` runs (``tests/docs_examples.py`` says what an example is), writing only
into temporary folders: ``git status`` of a fresh clone stays empty after each.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tests.docs_examples import ROOT, all_examples, doc_files, examples, fenced_blocks

# commands whose expected output the pages paste: checked line for line, in process (fast)
OUTPUT_CHECKED = ("validate", "verdict", "identify")
# shortened in the examples' run (the command's code path, not its numbers): Monte Carlo counts
SHORTEN = {"--seeds": 3, "--mc-seeds": 3, "--top": 1}
# written by the documented regeneration commands: sent to the temporary folder instead
OUTPUT_OPTIONS = ("--out", "--json", "--to")


def _env() -> dict:
    return {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {"MPLBACKEND": "Agg"}


def _fresh_clone(dest: Path) -> Path:
    """The working tree's tracked files (as they are now) committed into a new repository."""
    import shutil

    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                           check=True).stdout.decode().split("\0")
    for name in filter(None, files):
        src = ROOT / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@t", "-c", "commit.gpgsign=false"]
    for cmd in (["init", "-q"], ["add", "-A"], ["commit", "-q", "-m", "clone"]):
        subprocess.run([*git, *cmd], cwd=dest, check=True, capture_output=True)
    return dest


def _command(words: tuple[str, ...], tmp: Path) -> list[str]:
    """An example's words as a command of this interpreter: outputs under ``tmp``, Monte Carlo
    counts shortened (:data:`SHORTEN`)."""
    exe = {"loes-bench": [sys.executable, "-m", "bench"], "python": [sys.executable],
           "python3.11": [sys.executable], ".venv/bin/python": [sys.executable]}
    assert words[0] in exe, f"an example runs loes-bench or python, not {words[0]}"
    out = list(exe[words[0]])
    rest = list(words[1:])
    for i, w in enumerate(rest):
        prev = rest[i - 1] if i else ""
        if w.startswith("/tmp/"):
            w = str(tmp / w[len("/tmp/"):])
        elif prev in OUTPUT_OPTIONS and w != "-" and not w.startswith(str(tmp)):
            w = str(tmp / w)
        elif prev in SHORTEN:
            w = str(min(int(w), SHORTEN[prev]))
        out.append(w)
    if words[:2] == ("loes-bench", "run") and "--seeds" not in words:
        out += ["--seeds", str(SHORTEN["--seeds"])]
    if words[:2] == ("loes-bench", "tune"):
        out += [o for flag in ("--mc-seeds", "--top") if flag not in words
                for o in (flag, str(SHORTEN[flag]))]
    if words[:3] == ("python", "-m", "bench.design.input_study") and "--seeds" not in words:
        out += ["--seeds", str(SHORTEN["--seeds"])]
    if words[:3] == ("python", "-m", "bench.tools.lateral") and "--seeds" not in words:
        out += ["--seeds", str(SHORTEN["--seeds"])]
    if words[:2] == ("loes-bench", "perf"):
        out += ["--quick", *(() if "--seeds" in words else ("--seeds", str(SHORTEN["--seeds"])))]
    return out


def _status(clone: Path) -> str:
    return subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=clone,
                          capture_output=True, text=True, check=True).stdout


@pytest.mark.slow
def test_sphinx_builds_the_documentation_with_warnings_as_errors(tmp_path):
    before = _status(ROOT)
    done = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b",
                           "html", "-d", str(tmp_path / "doctrees"), str(ROOT / "docs"),
                           str(tmp_path / "html")], capture_output=True, text=True, env=_env())
    assert done.returncode == 0, done.stderr[-4000:]
    html = tmp_path / "html"
    for page in ["index", "commands", "api/index",
                 *(f"guide/{p.stem}" for p in (ROOT / "docs" / "guide").glob("*.md"))]:
        assert (html / f"{page}.html").is_file(), page
    # every page dropped into docs/ is reachable from the index (the glob)
    index = (html / "index.html").read_text()
    for page in (ROOT / "docs").glob("*.md"):
        if page.stem != "index":
            assert f'href="{page.stem}.html"' in index, page.name
    # the API reference carries the numpydoc docstrings
    api = (html / "api" / "index.html").read_text()
    assert "bench.loes.response" in api and "Parameters" in api
    assert _status(ROOT) == before  # the build wrote nothing into the checkout


def test_examples_are_found_and_only_console_blocks_hold_commands():
    found = all_examples()
    assert len(found) >= 20
    assert {ex.words[1] for ex in found if ex.words[0] == "loes-bench"} >= {
        "validate", "list", "truth", "verdict", "identify", "run", "report", "export",
        "compare", "check", "tune"}
    for path in doc_files():
        for lang, line, body in fenced_blocks(path):
            # a shell block that is not a console block would be an example no test runs
            assert lang not in ("bash", "sh", "shell", "shell-session"), (
                f"{path}:{line}: write a runnable command as a ```console block ('$ ' before "
                "it; tests/test_docs.py runs it), a synopsis with placeholders as ```text")
            if lang != "console":
                for text in body:
                    assert not text.startswith("$ "), f"{path}:{line}: '$ ' outside console"


def test_readme_is_a_front_door():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    for command in ("python3.11 -m bench.tools.bootstrap table2",
                    "python3.11 -m bench.tools.bootstrap test",
                    "python3.11 -m bench.tools.bootstrap setup"):
        assert command in text
    from bench.tools.bootstrap import JOBS

    assert set(JOBS) == {"setup", "table2", "test"}
    assert len([ex for ex in examples(ROOT / "README.md") if ex.output]) >= 3
    for link in re.findall(r"\]\((docs/[^)#]+)", text):
        assert (ROOT / link).is_file(), link
    scenario = next(body for lang, _, body in fenced_blocks(ROOT / "README.md")
                    if lang == "toml")
    assert len([ln for ln in scenario if ln.strip()]) <= 13


def test_readme_scenario_is_valid_and_runs(tmp_path, capsys):
    from bench.cli import main

    body = next(body for lang, _, body in fenced_blocks(ROOT / "README.md") if lang == "toml")
    (tmp_path / "scenarios").mkdir()
    (tmp_path / "models").symlink_to(ROOT / "models")
    path = tmp_path / "scenarios" / "my_f14.toml"
    path.write_text("\n".join(body) + "\n")
    assert main(["validate", str(path)]) == 0
    assert "ok (4 cases x 20 seeds)" in capsys.readouterr().out


@pytest.mark.parametrize("example", [ex for ex in all_examples() if ex.output],
                         ids=lambda ex: ex.where)
def test_pasted_output_is_the_commands_output(example, capsys, monkeypatch):
    """The output a page pastes under a command is what the command prints today."""
    from bench.cli import main

    assert example.words[0] == "loes-bench" and example.words[1] in OUTPUT_CHECKED
    monkeypatch.chdir(ROOT)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    code = main(list(example.words[1:]))
    out = capsys.readouterr().out
    assert code == 0
    assert [ln.rstrip() for ln in out.splitlines()] == list(example.output), (
        f"{example.where}: paste the command's output again")


@pytest.mark.slow
def test_every_example_command_runs_and_leaves_a_fresh_clone_clean(tmp_path):
    clone = _fresh_clone(tmp_path / "clone")
    shared = ROOT.parent / "shared"
    if shared.is_dir():  # the reference data beside the clone, as beside the checkout
        (tmp_path / "shared").symlink_to(shared)
    out = tmp_path / "out"
    out.mkdir()
    env = _env()
    where = subprocess.run([sys.executable, "-c", "import bench; print(bench.__file__)"],
                           cwd=clone, capture_output=True, text=True, env=env).stdout
    assert Path(where.strip()).is_relative_to(clone)  # the clone's code runs, not ROOT's
    for example in all_examples():
        if any("../shared" in w for w in example.words) and not shared.is_dir():
            continue  # the reference data are only beside the project's own checkout and in CI
        cmd = _command(example.words, out)
        done = subprocess.run(cmd, cwd=clone, capture_output=True, text=True, env=env)
        # exit 1 is a documented outcome of a check (the gate on 2 seeds, say); 2 is bad usage
        assert done.returncode in (0, 1), (example.where, cmd, done.stderr[-2000:])
        assert _status(clone) == "", (example.where, _status(clone))
