"""Small rendered re-id data sets for the re-id and personnel tests, rendered once a session."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from tests.support.procs import REPO

ENROL = ("--roster", "--seeds", "0-0", "--samples", "32")
"""The eight workers, four photos each: the enrolment photos."""
QUERY = ("--roster", "--intruders", "4", "--seeds", "1-1", "--samples", "48")
"""The same workers seen again (another seed: other places, distances and angles), and four
intruders, four views each."""


def render_reid(base: Path, args: tuple[str, ...]) -> Path:
    """`python -m fleet.dataset reid ARGS` into base (reused if a test already rendered it)."""
    out = base / ("reid" + "".join(a.replace("-", "_") for a in args))
    if not (out / "manifest.json").exists():
        env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
        subprocess.run([sys.executable, "-m", "fleet.dataset", "reid", *args, "--out", str(out), "--quiet"],
                       check=True, cwd=REPO, env=env, timeout=120)
    return out
