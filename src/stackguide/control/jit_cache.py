"""casadi's jit, compiled once per problem: jit-compiled NLP solvers cached on disk.

An entry is three files in the cache folder (``cache_dir()``): ``jit_<key>_<token>.so``, the
shared library casadi's jit compiled from the solver's generated C code;
``jit_<key>_<token>.casadi``, the solver serialized with ``jit_serialize="link"``, which names
that library by its absolute path; and the manifest ``<key>.json``, naming both with the SHA-256
of each as written. The key hashes everything the compiled code and the solver depend on: the
NLP's expressions (the serialized casadi Function of x, p -> f, g), the solver plugin, its name
and options (compiler flags included; Function-valued options serialized), the casadi version
and the machine.

The compiler's optimisation level is ``$STACKGUIDE_JIT_OPT`` (one of 0, 1, 2, 3, s; default 2,
gcc's ``-O2``); it is one of the flags the key hashes. Measured on the quick profile's
problems: the model-based problem compiles in 22 s at 2, 8 s at 1 and 3 s at 0, and solves in
0.79, 0.89 and 1.14 ms per step (the learned ones up to 2x slower at 0), with the same
iterates bit for bit; the tests compile at 0.

A hit reads the manifest, checks both files against their checksums and then does one
``casadi.Function.load`` (casadi dlopens the library; no compiler runs). The check comes first
because a damaged library does not fail to load, it crashes the process: a truncated one with a
bus error, overwritten bytes with a segfault.

A miss, or an entry that fails its check or its load (truncated, overwritten, its library gone,
its manifest unreadable), compiles into files of their own (random token), then writes the
manifest under a temporary name and renames it into place (``os.replace``): processes that
compile the same key at once each leave a complete entry, the last rename wins. An unwritable
cache folder compiles in a scratch folder, as without a cache. Clear the cache by deleting the
folder.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import platform
import secrets
import tempfile
from collections.abc import Iterator
from pathlib import Path

import casadi as ca

from stackguide.base.errors import ConfigError

log = logging.getLogger(__name__)

CACHE_ENV = "STACKGUIDE_JIT_CACHE"
OPT_ENV = "STACKGUIDE_JIT_OPT"
OPT_LEVELS = ("0", "1", "2", "3", "s")
FORMAT = "2"  # bump when the entry layout changes


def cache_dir() -> Path:
    """``$STACKGUIDE_JIT_CACHE``, else ``$XDG_CACHE_HOME/stackguide/casadi-jit`` (default
    ``~/.cache``); absolute, since an entry names its library by its path."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV]).expanduser().resolve()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base).expanduser().resolve() / "stackguide" / "casadi-jit"


def optimisation_flag() -> str:
    """gcc's optimisation flag for the jit, ``-O<level>`` from ``$STACKGUIDE_JIT_OPT`` (default
    ``-O2``); a ConfigError naming the variable for any other value."""
    level = os.environ.get(OPT_ENV, "2")
    if level not in OPT_LEVELS:
        raise ConfigError(f"{OPT_ENV}={level!r}: expected gcc's optimisation level, one of "
                          f"{', '.join(OPT_LEVELS)}")
    return f"-O{level}"


def problem_key(name: str, plugin: str, problem: dict, opts: dict) -> str:
    """Hex digest (32) of what determines the compiled solver; ``problem`` holds x, p, f, g."""
    nlp = ca.Function("nlp", [problem["x"], problem["p"]], [problem["f"], problem["g"]])
    digest = hashlib.sha256()
    for part in (FORMAT, ca.__version__, platform.machine(), name, plugin,
                 json.dumps(opts, sort_keys=True, default=_serialized), nlp.serialize()):
        digest.update(part.encode())
        digest.update(b"\0")
    return digest.hexdigest()[:32]


def _serialized(value: object) -> str:
    if isinstance(value, ca.Function):
        return value.serialize()
    raise TypeError(f"cannot hash option value {value!r}")


def nlpsol(name: str, plugin: str, problem: dict, opts: dict,
           cache: Path | None) -> tuple[ca.Function, bool]:
    """``casadi.nlpsol(name, plugin, problem, opts)`` with jit options in ``opts``, from
    ``cache`` when it holds the problem, else compiled (and stored there unless ``cache`` is
    None). Returns the solver and whether it came from the cache."""
    if cache is None:
        return _compile(name, plugin, problem, opts), False
    key = problem_key(name, plugin, problem, opts)
    manifest = cache / f"{key}.json"
    if manifest.exists():
        try:
            solver = _load(cache, manifest)
            with _scratch():  # loading writes an empty jit_tmp*.c to the working folder
                return ca.Function.load(str(solver)), True
        except (OSError, RuntimeError, ValueError) as err:
            log.warning("jit cache: %s does not load (%s); compiling again", manifest,
                        str(err).splitlines()[0])
    try:
        cache.mkdir(parents=True, exist_ok=True)
        writable = os.access(cache, os.W_OK | os.X_OK)
    except OSError:
        writable = False
    if not writable:
        log.warning("jit cache: %s is not writable; compiling without it", cache)
        return _compile(name, plugin, problem, opts), False
    token = f"jit_{key}_{secrets.token_hex(4)}"  # jit_name: a C identifier
    library = {"directory": f"{cache}{os.sep}", "name": token, "temp_suffix": False,
               "cleanup": False}
    solver = _compile(name, plugin, problem, opts | {
        "jit_name": token, "jit_temp_suffix": False, "jit_serialize": "link",
        "jit_options": opts.get("jit_options", {}) | library})
    (cache / f"{token}.o").unlink(missing_ok=True)
    saved, partial = cache / f"{token}.casadi", cache / f"{token}.json.tmp"
    try:
        solver.save(str(saved))
        files = {"solver": saved.name, "library": f"{token}.so"}
        record = {"format": FORMAT} | {
            role: {"file": file, "sha256": _sha256(cache / file)}
            for role, file in files.items() if (cache / file).exists()}
        partial.write_text(json.dumps(record, indent=1))
        os.replace(partial, manifest)
    except (OSError, RuntimeError) as err:
        log.warning("jit cache: %s not stored (%s)", manifest, str(err).splitlines()[0])
        partial.unlink(missing_ok=True)
        return solver, False
    log.info("jit cache: compiled %s into %s", name, manifest)
    return solver, False


def _load(cache: Path, manifest: Path) -> Path:
    """The solver file of the entry ``manifest``, after checking it and its library against
    their recorded SHA-256; ValueError naming what does not match (or OSError)."""
    try:
        record = json.loads(manifest.read_text())
        files = {role: record[role] for role in ("solver", "library") if role in record}
        if record.get("format") != FORMAT or "solver" not in files:
            raise ValueError("not an entry of this format")
        paths = {role: cache / Path(item["file"]).name  # never outside the cache folder
                 for role, item in files.items()}
        for role, path in paths.items():
            if _sha256(path) != files[role]["sha256"]:
                raise ValueError(f"its {role} {path.name} differs from the one it compiled")
    except (KeyError, TypeError, json.JSONDecodeError) as err:
        raise ValueError(f"an unreadable manifest ({type(err).__name__})") from None
    return paths["solver"]


def _sha256(path: Path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _compile(name: str, plugin: str, problem: dict, opts: dict) -> ca.Function:
    with _scratch():  # jit writes its C sources to the working folder
        return ca.nlpsol(name, plugin, problem, opts)


@contextlib.contextmanager
def _scratch() -> Iterator[None]:
    """Run the block in a temporary working folder, deleted afterwards."""
    with tempfile.TemporaryDirectory(prefix="stackguide-jit-") as tmp, contextlib.chdir(tmp):
        yield
