"""DVC deps follow the imports: every project file a stage's command can import is among the
stage's deps (the file itself or a folder holding it), and the library never imports upward."""

import re
from pathlib import Path

import pytest
import yaml
from import_closure import ROOT, SRC, closure, direct_imports, module_file

# the library's layers, lowest first: a module may import its own layer and the ones below
LAYERS = ("base", "sim", "data", "models", "control", "analysis", "bench", "plots", "report",
          "pipeline")


def stages() -> list[tuple[str, str, list[str]]]:
    """(stage name, command, deps) for every stage of dvc.yaml."""
    spec = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    bodies = {name: s.get("do", s) for name, s in spec.items()}  # foreach stages: in `do`
    return [(name, s["cmd"], s.get("deps", [])) for name, s in bodies.items()]


def covered(path: Path, deps: list[str]) -> bool:
    return any(path == Path(d) or Path(d) in path.parents for d in deps)


@pytest.mark.parametrize("name, cmd, deps", stages(), ids=[s[0] for s in stages()])
def test_every_file_a_stage_can_import_is_among_its_deps(name, cmd, deps):
    scripts = re.findall(r"stages/\w+\.py", cmd)
    assert scripts, f"{name}: no stage script in its command"
    needed = set().union(*(closure(ROOT / s) for s in scripts))
    missing = sorted(str(p) for p in needed if not covered(p, deps))
    assert not missing, f"dvc.yaml stage {name} lacks deps: {missing}"
    # and no dep names a project source that is not there (a stale path after a move)
    stale = [d for d in deps if d.startswith("src/") and not (ROOT / d).exists()]
    assert not stale, f"dvc.yaml stage {name} depends on missing {stale}"


def test_the_closure_sees_imports_inside_functions(tmp_path):
    script = tmp_path / "s.py"
    script.write_text("def f():\n    from stackguide.sim.world import World\n")
    assert Path("src/stackguide/sim/world.py") in closure(script)
    assert Path("src/stackguide/sim/__init__.py") in closure(script)  # parents run too


@pytest.mark.parametrize("path", sorted(p for p in SRC.joinpath("stackguide").rglob("*.py")
                                        if len(p.relative_to(SRC).parts) > 2),
                         ids=lambda p: str(p.relative_to(SRC)))
def test_the_library_imports_only_its_own_layer_and_the_ones_below(path):
    layer = path.relative_to(SRC).parts[1]
    assert layer in LAYERS, f"{path}: a folder that is not a layer"
    above = [str(p) for p in closure(path) if len(p.parts) > 3 and p.parts[1] == "stackguide"
             and LAYERS.index(p.parts[2]) > LAYERS.index(layer)]
    assert not above, f"{path.relative_to(ROOT)} ({layer}) can import {above}"
    assert module_file("stackguide." + layer) is not None


def test_no_two_modules_of_the_library_import_each_other():
    """No cycle of length 2 among the library's modules (packages' __init__ files aside: a
    module imports its parents by being imported), at module level or inside a function."""
    modules = [p for p in SRC.joinpath("stackguide").rglob("*.py") if p.name != "__init__.py"]
    imports = {p.resolve(): {q.resolve() for q in direct_imports(p)} for p in modules}
    pairs = sorted({tuple(sorted((str(a.relative_to(SRC)), str(b.relative_to(SRC)))))
                    for a, deps in imports.items() for b in deps
                    if b in imports and b != a and a in imports[b]})
    assert not pairs, f"modules importing each other: {pairs}"
