"""The CPU kernels pinned to the AVX2 level (base.kernels): which variables are set, on which
CPUs, that a user's own choice is kept, and that the pin is in force in a stage's process."""

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from stackguide.base.kernels import PINS, has_avx2_and_fma, pin_cpu_kernels

ROOT = Path(__file__).resolve().parents[1]
AVX2 = "flags\t\t: fpu sse2 avx fma bmi2 avx2 movbe\n"


def cpuinfo(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "cpuinfo"
    path.write_text("processor\t: 0\nvendor_id\t: AuthenticAMD\n" + text)
    return path


@given(user=st.dictionaries(st.sampled_from(sorted(PINS)), st.sampled_from(["x", "AUTO", ""])))
def test_every_pin_is_set_unless_the_environment_sets_it(tmp_path_factory, user):
    info = cpuinfo(tmp_path_factory.mktemp("cpu"), AVX2)
    environ = {"PATH": "/bin", **user}
    chosen = pin_cpu_kernels(environ, info, machine="x86_64")
    assert chosen == {k: v for k, v in PINS.items() if k not in user}
    assert environ == {"PATH": "/bin", **PINS, **user}  # the user's own values kept


@pytest.mark.parametrize(("flags", "machine"), [
    ("flags\t\t: fpu sse2 avx fma\n", "x86_64"),      # no AVX2: its kernels would not run
    ("flags\t\t: fpu sse2 avx avx2\n", "x86_64"),     # no FMA
    ("", "x86_64"),                                   # no flags line
    (AVX2, "aarch64"),                                # another architecture
])
def test_nothing_is_pinned_on_a_cpu_without_avx2_and_fma(tmp_path, flags, machine):
    environ: dict[str, str] = {}
    assert pin_cpu_kernels(environ, cpuinfo(tmp_path, flags), machine=machine) == {}
    assert environ == {}


def test_an_unreadable_cpuinfo_pins_nothing(tmp_path):
    assert not has_avx2_and_fma(tmp_path / "missing")


def kernels_in_a_fresh_process(env: dict[str, str]) -> tuple[dict[str, str], str, str]:
    """(the pins' variables, OpenBLAS' core, torch's CPU capability) of a fresh process that
    imports the package, then numpy and torch."""
    code = ("import json, os, stackguide, numpy, torch, threadpoolctl; "
            "print(json.dumps({k: os.environ.get(k) for k in stackguide.base.kernels.PINS})); "
            "print(*[i['architecture'] for i in threadpoolctl.threadpool_info() "
            "if i['internal_api'] == 'openblas'], torch.backends.cpu.get_cpu_capability())")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout.splitlines()
    core, capability = out[1].split()
    return json.loads(out[0]), core, capability


@pytest.mark.skipif(not has_avx2_and_fma(), reason="the pins apply to CPUs with AVX2 and FMA")
def test_a_process_of_the_package_runs_the_avx2_kernels_unless_told_otherwise():
    env = {k: v for k, v in os.environ.items() if k not in PINS}
    env["PYTHONPATH"] = str(ROOT / "src")
    assert kernels_in_a_fresh_process(env) == (PINS, "Haswell", "AVX2")
    # the libraries obey the variables, and a user's own choice stands
    told = {**env, "OPENBLAS_CORETYPE": "Sandybridge", "ATEN_CPU_CAPABILITY": "default"}
    assert kernels_in_a_fresh_process(told) == (
        {**PINS, "OPENBLAS_CORETYPE": "Sandybridge", "ATEN_CPU_CAPABILITY": "default"},
        "Sandybridge", "DEFAULT")


@pytest.mark.parametrize("stage", sorted((ROOT / "stages").glob("*.py")), ids=lambda p: p.name)
def test_a_stage_imports_the_package_before_any_library_that_loads_numpy(stage):
    """The pins act only if set before numpy or torch loads: a stage's first import outside
    the standard library is the package's."""
    for node in ast.parse(stage.read_text()).body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""])
            outside = [n for n in names if n.split(".")[0] not in sys.stdlib_module_names
                       and n != "__future__"]
            if outside:
                assert outside[0].split(".")[0] == "stackguide", (stage.name, outside)
                return
    pytest.fail(f"{stage.name} imports nothing of the package")
