"""Atomic, deterministic file writes and content hashes.

Every output of the study is written to a temporary file in the destination folder and renamed
into place, so an interrupted or failed run never leaves a half-written file that a later stage
could take for a good one, and an existing good file is replaced only by a complete new one.

A folder output (``atomic_dir``) carries a marker file, ``.stackguide-output.json``, naming the
stage that wrote it and the files it wrote there. An existing folder is replaced only if it is
empty or an earlier output of the same stage holding no file but those its marker lists;
anything else, and the folders a mistyped ``out`` could wipe (``/``, the current folder,
``$HOME``, the project checkout and their ancestors), is refused (``output_dir_problem``, the
one rule used by the stages' pre-flight checks and by the write). No output, file or folder,
is written inside a folder output (``inside_output``): a stage never writes into another's.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import hashlib
import io
import json
import logging
import math
import os
import re
import shutil
import stat
import tempfile
import zipfile
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from stackguide.base.errors import require

log = logging.getLogger(__name__)

# zip entries carry a timestamp; a fixed one makes identical arrays give identical bytes
_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)


class OutputError(RuntimeError):
    """An output could not be written (bad path, full disk, ...); nothing was left behind."""


def _temporary_prefix(path: Path) -> str:
    """The name start of this process's temporaries for ``path``: ``.<name>.<pid>-``."""
    return f".{path.name}.{os.getpid()}-"


_STALE = re.compile(r"\.(?P<name>.+)\.(?:(?P<pid>\d+)-[A-Za-z0-9_]+\.tmp|old-(?P<old>\d+))")


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` runs on this machine (any user's)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


def _check_removable(folder: Path) -> None:
    """OSError unless every folder in ``folder`` lets this user remove what it holds (an
    earlier output replaced must be removed whole, or its copy would stay beside the new)."""
    for top, dirs, _ in os.walk(folder):
        if not os.access(top, os.W_OK | os.X_OK):
            raise OSError(errno.EACCES, f"{top} is not writable by this user, so the earlier "
                          "output cannot be removed")
        dirs[:] = [d for d in dirs if not os.path.islink(os.path.join(top, d))]


def clear_stale_temporaries(path: Path) -> list[Path]:
    """Remove what killed writers of ``path`` left beside it: our temporaries
    ``.<name>.<pid>-<random>.tmp`` and set-aside old outputs ``.<name>.old-<pid>`` whose
    process is gone (a live pid, or a name of any other form, is left alone). Returns what
    was removed; one that cannot be removed raises OutputError naming it."""
    removed = []
    try:
        entries = list(path.parent.iterdir()) if path.parent.is_dir() else []
    except OSError:
        return removed
    for entry in entries:
        m = _STALE.fullmatch(entry.name)
        if m is None or m["name"] != path.name or _alive(int(m["pid"] or m["old"])):
            continue
        try:
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
        except FileNotFoundError:  # another run cleared it first
            continue
        except OSError as err:
            raise OutputError(f"cannot remove {entry}, left by a killed run of this stage: "
                              f"{err.strerror or err}") from err
        removed.append(entry)
    if removed:
        log.warning("removed %s, left by a killed run", ", ".join(p.name for p in removed))
    return removed


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` if the block succeeds.

    On any exception the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    _refuse_special(path)
    _refuse_writes_in(path.parent, path)
    clear_stale_temporaries(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=_temporary_prefix(path), suffix=".tmp",
                                   dir=path.parent)
        os.close(fd)
    except OSError as err:
        raise OutputError(f"cannot write {path}: {err.strerror or err}") from err
    tmp = Path(tmp)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise OutputError(f"cannot write {path}: {err.strerror or err}") from err
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike, *, stage: str) -> Iterator[Path]:
    """Yield a temporary folder next to ``path``; on success it replaces ``path`` as a whole.

    The folder gets the marker file naming ``stage`` and the files written in the block
    (written last, before the rename). An existing ``path`` is replaced only if it is an
    earlier output of the same stage holding only the files its marker lists, or an empty
    folder (nothing to lose), DVC's ``.gitignore`` of the folder aside (kept as it is);
    anything else raises OutputError and is left as it was (``output_dir_problem``). The rule
    is checked on entry and again just before the rename, since the folder may appear or change
    while the block runs. On any exception the temporary folder is removed and ``path`` is left
    as it was.
    """
    path = Path(path)
    _refuse_dir(path, stage)
    clear_stale_temporaries(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=_temporary_prefix(path), suffix=".tmp",
                                    dir=path.parent))
    except OSError as err:
        raise OutputError(f"cannot write {path}: {err.strerror or err}") from err
    try:
        yield tmp
        (tmp / MARKER).write_bytes(marker_bytes(stage, _entries(tmp)))
        os.chmod(tmp, 0o777 & ~_UMASK)
        _refuse_dir(path, stage)
        if path.is_dir() and dvc_gitignore(path) and not (tmp / DVC_GITIGNORE).exists():
            shutil.copy2(path / DVC_GITIGNORE, tmp / DVC_GITIGNORE)  # DVC's file: kept
        old = None
        if path.exists():
            _check_removable(path)
            old = path.with_name(f".{path.name}.old-{os.getpid()}")
            os.replace(path, old)
        os.replace(tmp, path)
        if old is not None:
            try:
                shutil.rmtree(old)
            except OSError as err:  # changed while we ran: the new output stands
                raise OutputError(f"wrote {path}, but cannot remove the earlier output, set "
                                  f"aside as {old}: {err.strerror or err}") from err
    except OSError as err:
        shutil.rmtree(tmp, ignore_errors=True)
        raise OutputError(f"cannot write {path}: {err.strerror or err}") from err
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


@contextlib.contextmanager
def atomic_files(folder: str | os.PathLike) -> Iterator[Path]:
    """Write a set of files into ``folder`` all or none: yield an empty staging folder; when
    the block succeeds, each file written there (subfolders too) replaces the file of the same
    relative path under ``folder``, only once all are complete.

    For stages whose files share a folder with other stages' (metrics/ holds evaluate's and
    ablation's): files of ``folder`` outside the set are left alone. On any exception in the
    block nothing under ``folder`` changes; the replacing moves each old file aside first and
    puts every one back if a rename fails. The staging folder is hidden inside ``folder`` (one
    file system, so every move is a rename) and removed in all cases.
    """
    folder = Path(folder)
    _refuse_writes_in(folder, folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=".staging-", dir=folder))
    except OSError as err:
        raise OutputError(f"cannot write {folder}: {err.strerror or err}") from err
    new, old = staging / "new", staging / "old"
    keep = False
    try:
        new.mkdir()
        yield new
        files = sorted(p.relative_to(new) for p in new.rglob("*") if not p.is_dir())
        for rel in files:
            _refuse_special(folder / rel)
        moved: list[tuple[Path, Path | None]] = []
        try:
            for rel in files:
                dest, backup = folder / rel, None
                dest.parent.mkdir(parents=True, exist_ok=True)
                if dest.exists():
                    backup = old / rel
                    backup.parent.mkdir(parents=True, exist_ok=True)
                    os.replace(dest, backup)
                moved.append((dest, backup))
                os.chmod(new / rel, 0o666 & ~_UMASK)
                os.replace(new / rel, dest)
        except BaseException:
            for dest, backup in reversed(moved):
                try:  # put back as many as the disk allows
                    if backup is not None:
                        os.replace(backup, dest)
                    else:
                        dest.unlink(missing_ok=True)
                except OSError:
                    keep = True  # an old file is only in the staging folder: never remove it
            raise
    except OSError as err:
        where = f" (old files left in {old})" if keep else ""
        raise OutputError(f"cannot write {folder}: {err.strerror or err}{where}") from err
    finally:
        if not keep:
            shutil.rmtree(staging, ignore_errors=True)


# in every folder output: {"files": [<what the stage wrote, relative>], "stage": <its name>}
MARKER = ".stackguide-output.json"
MARKER_MAX_BYTES = 1 << 20


def marker_bytes(stage: str, files: Iterable[str]) -> bytes:
    """The marker file of a folder written by ``stage`` holding ``files`` (relative posix
    paths): deterministic, the files sorted (DVC hashes the folder)."""
    if not isinstance(stage, str) or not stage:
        raise ValueError(f"stage must be a non-empty name, got {stage!r}")
    record = {"files": sorted(files), "stage": stage}
    return (json.dumps(record, indent=2, sort_keys=True) + "\n").encode()


def read_marker(folder: str | os.PathLike) -> tuple[str, frozenset[str] | None] | None:
    """(stage, files) of the marker in ``folder``, files None if it lists none (a marker of an
    older version, or a list that is not one of names); None if it has no readable marker
    naming a stage."""
    marker = Path(folder) / MARKER
    try:
        if not marker.is_file() or marker.stat().st_size > MARKER_MAX_BYTES:
            return None
        record = json.loads(marker.read_bytes())
    except (OSError, ValueError, RecursionError):
        return None
    stage = record.get("stage") if isinstance(record, dict) else None
    if not isinstance(stage, str) or not stage:
        return None
    files = record.get("files")
    listed = isinstance(files, list) and all(isinstance(f, str) for f in files)
    return stage, frozenset(files) if listed else None


def marker_stage(folder: str | os.PathLike) -> str | None:
    """The stage named by the marker in ``folder``; None if it has none or it is unreadable."""
    found = read_marker(folder)
    return None if found is None else found[0]


DVC_GITIGNORE = ".gitignore"  # DVC's own list of the cached outputs in a folder: /<name> lines
_DVC_GITIGNORE_MAX_BYTES = 1 << 16


def dvc_gitignore(folder: Path) -> bool:
    """Whether ``folder`` holds DVC's bookkeeping for outputs inside it: a regular file
    ``.gitignore`` whose every non-blank line is ``/<name>`` (DVC writes one such line for each
    cached output of the folder), no pattern, no path below the folder."""
    path = folder / DVC_GITIGNORE
    try:
        if path.is_symlink() or not path.is_file() or (
                path.stat().st_size > _DVC_GITIGNORE_MAX_BYTES):
            return False
        lines = [line.strip() for line in path.read_text().splitlines() if line.strip()]
    except (OSError, UnicodeDecodeError):
        return False
    return bool(lines) and all(
        line.startswith("/") and len(line) > 1 and not any(c in line[1:] for c in "/*?[!\\")
        for line in lines)


def _entries(folder: Path) -> list[str]:
    """Everything under ``folder`` but its subfolders (files, links, ...), as sorted relative
    posix paths, the marker excepted; OSError if a subfolder cannot be read."""
    def fail(err: OSError) -> None:
        raise err

    found = []
    for top, dirs, files in os.walk(folder, onerror=fail):
        rel = Path(top).relative_to(folder)
        found += [(rel / name).as_posix() for name in files]
        found += [(rel / name).as_posix() for name in dirs if Path(top, name).is_symlink()]
    return sorted(set(found) - {MARKER})


def name_few(names: Sequence[str], limit: int = 3) -> str:
    """At most ``limit`` of ``names``, comma-separated, then "and N more" for the rest."""
    shown = ", ".join(names[:limit])
    return shown if len(names) <= limit else f"{shown} and {len(names) - limit} more"


def inside_output(folder: str | os.PathLike) -> str | None:
    """Why nothing may be written in ``folder``: it or a folder above it (symlinks resolved) is
    a folder output, its marker naming a stage; None if none is. The temporary folder
    ``atomic_dir`` fills gets its marker only just before its rename, so the writes into it
    stay allowed."""
    try:
        target = Path(folder).resolve()
    except (OSError, RuntimeError):  # e.g. a symlink loop: the folders as written
        target = Path(os.path.abspath(folder))
    for above in (target, *target.parents):
        stage = marker_stage(above)
        if stage is not None:
            return (f"{above} is an output of stage {stage}, nothing may be written inside it; "
                    "choose a path outside it")
    return None


def output_problem(path: str | os.PathLike) -> str | None:
    """Why ``path`` cannot be written as an output file, or None if it looks writable.

    Checked before a stage does any work: the path must not be an existing non-regular file
    (a folder, a device such as /dev/full) and its nearest existing ancestor must be a folder
    this user may write into (``parent_problem``).
    """
    path = Path(path)
    if path.exists() and not path.is_file():
        return "it exists and is not a regular file"
    return parent_problem(path)


def parent_problem(path: Path) -> str | None:
    """Why nothing can be created at ``path``: its nearest existing ancestor is not a folder, or
    this process may not write into it (``os.access``: for a new entry or the rename of a
    temporary one), or it lies inside a folder output (``inside_output``); None if it can."""
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                return f"{parent} is not a folder"
            if not os.access(parent, os.W_OK | os.X_OK):
                return f"{parent} is not writable by this user"
            break
    return inside_output(path.parent)


def output_dir_problem(path: str | os.PathLike, stage: str) -> str | None:
    """Why ``path`` cannot be written as an output folder of ``stage`` (``atomic_dir``), or None.

    Refused whatever their content: ``/``, the current folder, ``$HOME``, the project checkout
    and every ancestor of those (symlinks resolved), and a symbolic link as the folder itself.
    An existing folder is accepted only if it is empty (nothing to lose) or an earlier output
    of the same stage (its marker names ``stage``) holding no file but those its marker lists.
    A marker without a list (written by an older version) cannot tell the stage's files from
    anyone else's, so its folder is accepted only if it holds nothing but the marker. DVC's
    ``.gitignore`` of the folder's cached outputs (``dvc_gitignore``) is neither: it is
    allowed, and ``atomic_dir`` carries it over unchanged. The
    nearest existing ancestor must be a writable folder outside any folder output
    (``parent_problem``).
    """
    marker_bytes(stage, ())  # a bad stage name is a programming error, not bad input
    path = Path(path)
    problem = _protected(path)
    if problem is not None:
        return problem
    if path.is_symlink():
        return "it is a symbolic link; give the folder it points to, or another out"
    if path.exists() and not path.is_dir():
        return "it exists and is not a folder"
    problem = parent_problem(path)
    if problem is not None or not path.exists():
        return problem
    try:
        with os.scandir(path) as entries:
            empty = next(entries, None) is None
    except OSError as err:
        return f"it cannot be read ({err.strerror or err})"
    if empty:
        return None
    found, listed = read_marker(path) or (None, None)
    if found != stage:
        why = (f"it holds no valid {MARKER}" if found is None
               else f"its {MARKER} names stage {found}")
        return (f"it exists and is not an earlier output of stage {stage}: {why}; remove it "
                "yourself or choose another out")
    try:
        entries = _entries(path)
    except OSError as err:
        return f"it cannot be read ({err.strerror or err})"
    if dvc_gitignore(path):  # DVC's, about the outputs in it: kept by atomic_dir
        entries = [e for e in entries if e != DVC_GITIGNORE]
    if listed is None:
        if not entries:
            return None
        return (f"its {MARKER} is from an older version and lists no files, so what stage "
                f"{stage} wrote cannot be told from anything else it holds "
                f"({name_few(entries)}); remove it yourself or choose another out")
    foreign = [e for e in entries if e not in listed]
    if foreign:
        return (f"it holds files stage {stage} did not write: {name_few(foreign)}; move them "
                "or choose another out")
    return None


def _refuse_dir(path: Path, stage: str) -> None:
    problem = output_dir_problem(path, stage)
    if problem is not None:
        raise OutputError(f"cannot write {path}: {problem}")


@functools.cache
def project_root() -> Path | None:
    """The checkout holding this package: the nearest parent with pyproject.toml or dvc.yaml."""
    here = Path(__file__).resolve()
    return next((p for p in here.parents
                 if (p / "pyproject.toml").is_file() or (p / "dvc.yaml").is_file()), None)


def _protected(path: Path) -> str | None:
    """Why ``path`` is a folder no output may replace, whatever it holds, or None."""
    try:
        target = path.resolve()
    except (OSError, RuntimeError) as err:  # e.g. a symlink loop
        return f"its path cannot be resolved ({err})"

    def at_or_above(folder: Path) -> bool:
        return target == folder or target in folder.parents

    if target == Path(target.anchor):
        return "it is the root of the file system"
    try:
        if at_or_above(Path.cwd().resolve()):
            return "it is the current folder or one of its ancestors"
    except OSError:  # the current folder was removed
        pass
    home = os.environ.get("HOME")
    if home and at_or_above(Path(home).resolve()):
        return "it is $HOME or one of its ancestors"
    root = project_root()
    if root is not None and at_or_above(root):
        return f"it is the project checkout {root} or one of its ancestors"
    return None


def _refuse_special(path: Path) -> None:
    """Outputs replace regular files only: never a device such as /dev/full, or a folder."""
    if path.exists() and not path.is_file():
        raise OutputError(f"cannot write {path}: it exists and is not a regular file")


def _refuse_writes_in(folder: Path, target: Path) -> None:
    """OutputError naming ``target`` unless entries can be made in ``folder``: not under a
    regular file (mkdir would only say 'File exists'), not inside a folder output
    (``inside_output``)."""
    for parent in (folder, *folder.parents):
        if parent.exists():
            if not parent.is_dir():
                raise OutputError(f"cannot write {target}: {parent} is not a folder")
            break
    problem = inside_output(folder)
    if problem is not None:
        raise OutputError(f"cannot write {target}: {problem}")


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _current_umask()


def save_npz(path: str | os.PathLike, arrays: Mapping[str, np.ndarray]) -> None:
    """Write arrays to an uncompressed .npz atomically; same arrays, same bytes.

    Readable by ``numpy.load`` with ``allow_pickle=False`` (object arrays are refused).
    """
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED) as zf:
        for name, arr in arrays.items():
            arr = np.asarray(arr)
            if arr.dtype == object:
                raise TypeError(f"array {name!r} has dtype object; it would need pickle")
            buf = io.BytesIO()
            np.lib.format.write_array(buf, arr, allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_EPOCH)
            info.external_attr = 0o644 << 16
            zf.writestr(info, buf.getvalue())


def json_text(obj: Any, sort_keys: bool = True) -> str:
    """Indented JSON of obj, newline-terminated, that any strict parser reads: every float that
    is not finite becomes null, which in every JSON file of ours means "no number": undefined
    (the spread of one seed, a median over no runs) or unbounded (the clearance in a world
    without obstacles). Numpy scalars are written as the numbers they are."""
    return json.dumps(_finite_or_null(obj), indent=2, sort_keys=sort_keys,
                      allow_nan=False) + "\n"


def _finite_or_null(node: Any) -> Any:
    if isinstance(node, Mapping):
        return {k: _finite_or_null(v) for k, v in node.items()}
    if isinstance(node, list | tuple):
        return [_finite_or_null(v) for v in node]
    if isinstance(node, np.generic):
        node = node.item()
    if isinstance(node, float) and not math.isfinite(node):
        return None
    return node


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Write obj atomically as ``json_text`` (key-sorted)."""
    with atomic_path(path) as tmp:
        tmp.write_text(json_text(obj))


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write text atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def open_input(path: str | os.PathLike, max_bytes: int, error: type[Exception],
               what: str = "file") -> BinaryIO:
    """Open ``path`` for reading in binary if it is a regular file of at most ``max_bytes``;
    else raise ``error("<path>: ...")`` at once, before a byte is read.

    The one gate of every loader: opened non-blocking (a FIFO without a writer does not hang
    the open) and checked with fstat on the open descriptor (no race between check and read),
    so a FIFO, a device such as /dev/zero or a folder is refused by kind, and a regular file
    by its size. ``what`` names the input in the messages ("data file", ...).
    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except OSError as err:
        raise error(f"{path}: cannot read the {what} ({err.strerror or err})") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            kind = next((name for test, name in _KINDS if test(info.st_mode)), "a special file")
            raise error(f"{path}: {kind}, not a regular file; a {what} must be one")
        if info.st_size > max_bytes:
            raise error(f"{path}: {info.st_size} bytes, more than the {max_bytes} a {what} "
                        "can hold")
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_input(path: str | os.PathLike, max_bytes: int, error: type[Exception],
               what: str = "file") -> bytes:
    """The bytes of ``path`` through ``open_input``; a file grown past ``max_bytes`` since the
    check is refused too."""
    with open_input(path, max_bytes, error, what) as f:
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise error(f"{path}: more than the {max_bytes} bytes a {what} can hold")
    return data


def parse_json(data: bytes | str, error: type[Exception], prefix: str,
               constants: bool = True) -> Any:
    """The JSON document ``data``, or ``error(f"{prefix}not valid JSON (<why>)")``: bad UTF-8,
    bad syntax, NaN or Infinity unless ``constants``, or nesting deeper than the parser's
    recursion allows (about a thousand levels of ``[`` raise RecursionError, a traceback
    unless caught here)."""
    try:
        return json.loads(data, **({} if constants else {"parse_constant": _not_a_number}))
    except RecursionError:
        raise error(f"{prefix}not valid JSON (nested too deeply to parse)") from None
    except ValueError as err:  # JSONDecodeError, UnicodeDecodeError, a refused constant
        raise error(f"{prefix}not valid JSON ({err})") from None


def _not_a_number(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


def json_floats(node: Any, prefix: str = "") -> Iterator[tuple[str, float]]:
    """(field, value) of every float in a parsed JSON tree, fields as dotted paths
    (``config.world.dt``, ``spectrum[0][1]``): for checking that all are finite, since JSON as
    Python reads it admits NaN and Infinity."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield from json_floats(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from json_floats(v, f"{prefix}[{i}]")
    elif isinstance(node, float):
        yield prefix, node


def md5(path: str | os.PathLike) -> str:
    """md5 hex digest of a file's bytes (as DVC records it)."""
    h = hashlib.md5()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def check_output(path: str, key: str) -> None:
    """ConfigError naming ``key`` unless ``path`` can be written as an output file."""
    require(bool(path), key, path, "an output path")
    problem = output_problem(path)
    require(problem is None, key, path, f"a writable output path ({problem})")


def check_output_dir(path: str, key: str, stage: str, what: str = "output folder") -> None:
    """ConfigError naming ``key`` unless ``path`` can be written as an output folder of
    ``stage`` (``io.output_dir_problem``: new, empty, or an earlier output of that stage)."""
    require(bool(path), key, path, f"the path of the {what}")
    problem = output_dir_problem(path, stage)
    require(problem is None, key, path, f"a writable {what} ({problem})")
