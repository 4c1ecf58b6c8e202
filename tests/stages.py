"""How a test launches a stage by name: stages/<name>.py, or the study stage with the study's
config (stages/study.py --config-name <name>) for the study configs in conf/."""

import subprocess
import sys
from pathlib import Path

import forkserver

ROOT = Path(__file__).resolve().parents[1]


def _extends_study_base(name: str) -> bool:
    """Whether conf/<name>.yaml lists study_base, or another config that does, as a default."""
    path = ROOT / "conf" / f"{name}.yaml"
    parents = [line.strip()[2:] for line in path.read_text().splitlines()
               if line.startswith("  - ") and ":" not in line and "_self_" not in line]
    return "study_base" in parents or any(
        (ROOT / "conf" / f"{p}.yaml").is_file() and _extends_study_base(p) for p in parents)


STUDIES = {p.stem for p in (ROOT / "conf").glob("*.yaml") if _extends_study_base(p.stem)}


def stage_argv(name: str) -> list[str]:
    """The command line of stage ``name`` (a stage script or a study config), no overrides."""
    if name in STUDIES:
        return [sys.executable, str(ROOT / "stages" / "study.py"), "--config-name", name]
    return [sys.executable, str(ROOT / "stages" / f"{name}.py")]


def run_stage(name: str, *overrides: str, cwd,
              timeout: float = 600) -> subprocess.CompletedProcess[str]:
    """Run stage ``name`` with ``overrides`` in ``cwd``, its output captured as text; a stage
    still running after ``timeout`` seconds is killed and the test fails."""
    return forkserver.run([*stage_argv(name), *overrides], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)
