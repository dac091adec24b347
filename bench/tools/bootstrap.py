"""Set up the project's virtual environment from the lock file, then run a job.

Standard library only, so it runs on a fresh machine with nothing but Python 3.11 and a C
compiler::

    python3.11 -m bench.tools.bootstrap table2   # reproduce Table 2 into reports/table2/
    python3.11 -m bench.tools.bootstrap test     # ruff + every test tier, in parallel

The environment (``.venv``) is rebuilt only when ``requirements.lock`` or ``pyproject.toml``
changed since the last setup. The FMU of ``models/fmu/pitch_fbw`` is compiled into ``build/``.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
VENV = ROOT / ".venv"
BIN = VENV / "bin"
JOBS = {
    "setup": [],
    "table2": [[str(BIN / "loes-bench"), "run", "scenarios/table2.toml", "--out",
                "reports/table2", "--fresh", "--workers", "2"]],
    "test": [[str(BIN / "ruff"), "check", "."],
             [str(BIN / "python"), "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", "",
              "-n", "auto", "--durations=30"]],
}


def _stamp() -> str:
    h = hashlib.sha256()
    for name in ("requirements.lock", "pyproject.toml"):
        h.update((ROOT / name).read_bytes())
    return h.hexdigest()


def _run(cmd):
    print("+ " + " ".join(cmd), file=sys.stderr, flush=True)
    subprocess.run(cmd, cwd=ROOT, check=True)


def setup():
    """Create ``.venv`` and install the locked packages and the project (editable)."""
    stamp_file = VENV / ".loes-bench-stamp"
    if not (stamp_file.exists() and stamp_file.read_text() == _stamp()):
        if sys.version_info[:2] != (3, 11):
            sys.exit(f"loes-bench needs Python 3.11, this is {sys.version.split()[0]}")
        venv.EnvBuilder(with_pip=True, clear=True).create(VENV)
        pip = [str(BIN / "python"), "-m", "pip", "install", "--disable-pip-version-check", "-q"]
        _run([*pip, "-r", "requirements.lock"])
        _run([*pip, "--no-deps", "--no-build-isolation", "-e", "."])
        stamp_file.write_text(_stamp())
    fmu_build = ROOT / "bench" / "tools" / "fmu_build.py"
    if fmu_build.exists():
        _run([str(BIN / "python"), "-m", "bench.tools.fmu_build"])


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1 or argv[0] not in JOBS:
        print(f"usage: python3.11 -m bench.tools.bootstrap {{{','.join(JOBS)}}}", file=sys.stderr)
        return 2
    setup()
    os.environ.setdefault("MPLBACKEND", "Agg")
    try:
        for cmd in JOBS[argv[0]]:
            _run(cmd)
    except subprocess.CalledProcessError as exc:
        return exc.returncode or 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
