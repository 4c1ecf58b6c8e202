"""Interactive trajectories: generation with the exact follower, the file schema, and loading.

File layout (``.npz``, no pickle): ``xf`` (N, S+1, 4), ``uf`` (N, S, 2), ``xl`` (N, S+1, 4),
``ul`` (N, S, 2), all float64, and ``meta``, a JSON string with ``schema_version``, the
generating config (no output paths), the seed and the counts of dropped trajectories by reason.
At step k the follower answers the leader's next state: uf[:, k] = BR(xf[:, k], xl[:, k+1]).
"""

from __future__ import annotations

import json
import logging
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from tqdm.auto import tqdm

from stackguide.base import frozen
from stackguide.base.errors import ConfigError, DataFileError, SplitError, StageError
from stackguide.base.io import json_floats, open_input, parse_json, save_npz
from stackguide.sim.follower import FollowerCost, best_response
from stackguide.sim.leader import LeaderGenerator, sample_valid_positions
from stackguide.sim.world import World, heading_state

log = logging.getLogger(__name__)

SCHEMA_VERSION = 1
DYNAMICS_TOL = 1e-9
_ARRAYS = {"xf": 4, "uf": 2, "xl": 4, "ul": 2}


@dataclass(frozen=True)
class Interactions:
    """N interactive trajectories of length S (see the module docstring for shapes)."""

    xf: np.ndarray
    uf: np.ndarray
    xl: np.ndarray
    ul: np.ndarray
    meta: dict[str, Any]

    @property
    def n(self) -> int:
        return self.xf.shape[0]

    @property
    def length(self) -> int:
        return self.uf.shape[1]

    def arrays(self) -> dict[str, np.ndarray]:
        return {"xf": self.xf, "uf": self.uf, "xl": self.xl, "ul": self.ul}

    def subset(self, idx: np.ndarray) -> Interactions:
        """The trajectories at indices idx, same meta."""
        return Interactions(self.xf[idx], self.uf[idx], self.xl[idx], self.ul[idx], self.meta)


def generate(world: World, cost: FollowerCost, n: int, length: int, seed: int,
             leader: LeaderGenerator, goal_fraction: float, follower_half_width: float,
             config: dict[str, Any] | None = None, progress: bool = True) -> Interactions:
    """Generate exactly n trajectories of ``length`` steps, deterministic in ``seed``.

    Leaders start uniform over valid positions with uniform heading and are goal-directed with
    probability ``goal_fraction``, else random; followers start uniform in the square of half
    width ``follower_half_width`` around the leader's start (valid, uniform heading) and answer
    every leader step with the exact best response. A trajectory in which some state is invalid
    or the follower has no feasible control is dropped and replaced (none are expected: v = 0 is
    always feasible from a valid state); the counts go to ``meta["dropped"]``.
    """
    rng = np.random.default_rng(seed)
    kept: list[Interactions] = []
    dropped = {"follower_infeasible": 0, "invalid_state": 0}
    missing, rounds = n, 0
    while missing > 0:
        rounds += 1
        if rounds > 20:
            raise StageError(f"only {n - missing} of {n} trajectories are valid after 20 "
                             f"rounds (dropped: {dropped})")
        batch = _simulate(world, cost, missing, length, rng, leader, goal_fraction,
                          follower_half_width, progress)
        ok = batch.pop("feasible")
        valid = world.is_valid(batch["xf"][..., :2]).all(1) & world.is_valid(
            batch["xl"][..., :2]).all(1)
        dropped["follower_infeasible"] += int((~ok).sum())
        dropped["invalid_state"] += int((ok & ~valid).sum())
        keep = ok & valid
        kept.append(Interactions(**{k: v[keep] for k, v in batch.items()}, meta={}))
        missing -= int(keep.sum())
    meta = {"schema_version": SCHEMA_VERSION, "config": config or {}, "seed": int(seed),
            "n": int(n), "length": int(length), "dropped": dropped}
    return Interactions(*(np.concatenate([getattr(b, k) for b in kept])[:n] for k in _ARRAYS),
                        meta=meta)


def generate_bytes(n: int, length: int) -> int:
    """Bytes ``generate`` holds at its peak for n trajectories of ``length`` steps: the float64
    arrays xl, xf (n, length+1, 4) and ul, uf (n, length, 2), twice (a batch and the result)."""
    return 2 * 8 * n * (2 * 4 * (length + 1) + 2 * 2 * length)


def _simulate(world: World, cost: FollowerCost, n: int, length: int, rng: np.random.Generator,
              leader: LeaderGenerator, goal_fraction: float, half_width: float,
              progress: bool) -> dict[str, np.ndarray]:
    pl = sample_valid_positions(world, n, rng)
    xl0 = heading_state(pl[:, 0], pl[:, 1], rng.uniform(-np.pi, np.pi, n))
    pf = sample_valid_positions(world, n, rng, centre=pl, half_width=half_width)
    xf0 = heading_state(pf[:, 0], pf[:, 1], rng.uniform(-np.pi, np.pi, n))
    goal_directed = rng.random(n) < goal_fraction
    cruise = leader.nominal_speeds(n, rng)
    xl = np.empty((n, length + 1, 4))
    xf = np.empty((n, length + 1, 4))
    ul = np.empty((n, length, 2))
    uf = np.empty((n, length, 2))
    xl[:, 0], xf[:, 0] = xl0, xf0
    feasible = np.ones(n, dtype=bool)
    for k in tqdm(range(length), desc="generate", disable=not progress, leave=False):
        ul[:, k] = leader.controls(xl[:, k], goal_directed, cruise, rng)
        xl[:, k + 1] = world.step(xl[:, k], ul[:, k])
        u, ok = best_response(xf[:, k], xl[:, k + 1], cost, world)
        feasible &= ok
        uf[:, k] = np.where(ok[:, None], u, 0.0)  # dropped rows: keep the arrays finite
        xf[:, k + 1] = world.step(xf[:, k], uf[:, k])
    return {"xf": xf, "uf": uf, "xl": xl, "ul": ul, "feasible": feasible}


def save(path: str | Path, data: Interactions) -> None:
    """Write the data file atomically; identical data gives identical bytes."""
    meta = json.dumps(data.meta, sort_keys=True, allow_nan=False)
    save_npz(path, {**data.arrays(), "meta": np.array(meta)})


# The largest data file the schema allows: N x S transitions, 67 times the paper's 10^4 x 30
# (a study far beyond it is a change of this bound, not an accident). A transition takes at
# most 20 float64 (S = 1: two states and one control per robot), so a file of that size is at
# most 160 bytes a transition, plus the meta entry and the zip's headers.
MAX_TRANSITIONS = 2 * 10**7
MAX_META_BYTES = 1 << 20
MAX_FILE_BYTES = 160 * MAX_TRANSITIONS + MAX_META_BYTES + (1 << 16)
WHAT = "data file"


def open_data_file(path: str | Path) -> BinaryIO:
    """The data file at ``path`` opened for reading, if it is a regular file within
    ``MAX_FILE_BYTES`` (``io.open_input``); else DataFileError naming it."""
    return open_input(path, MAX_FILE_BYTES, DataFileError, WHAT)


def data_file_problem(path: str | Path) -> str | None:
    """Why the existing file ``path`` is not a data file of this project, or None if it is.

    Reads the small ``meta`` entry only (its ``schema_version``), not the arrays: for deciding
    whether an output path may be replaced, not for validating the data (that is ``load``).
    """
    try:
        with open_data_file(path) as raw, zipfile.ZipFile(raw) as zf:
            info = zf.getinfo("meta.npy")
            if info.file_size > MAX_META_BYTES:
                return "its meta entry is larger than a data file's"
            with zf.open(info) as f:
                meta = json.loads(str(np.lib.format.read_array(f, allow_pickle=False)))
    except DataFileError as err:
        return str(err).removeprefix(f"{path}: ")
    except KeyError:
        return "it has no meta entry"
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        return f"it is not a readable .npz file: {err}"
    except RecursionError:
        return "its meta entry is nested too deeply to parse"
    version = meta.get("schema_version") if isinstance(meta, dict) else None
    if version != SCHEMA_VERSION:
        return f"its meta has schema_version {version!r}, not {SCHEMA_VERSION}"
    return None


def load(path: str | Path, world: World | None = None) -> Interactions:
    """Read and validate a data file.

    Checks: a regular file within ``MAX_FILE_BYTES`` whose entries unpack to no more; the
    arrays and meta are present, shapes agree with (N, S+1, 4) / (N, S, 2), float64, finite;
    every meta field (``check_meta``: types, finite numbers, counts that match the arrays,
    the world it names); every position lies in the workspace of ``world`` (the file's world
    by default: in the box, clear of the obstacles); headings are unit vectors and every
    transition of both robots obeys the unicycle step of ``world`` to 1e-9.
    Raises DataFileError naming the file and the first problem found.
    """
    path = Path(path)
    with open_data_file(path) as raw:
        try:
            with np.load(raw, allow_pickle=False) as npz:
                unpacked = sum(info.file_size for info in npz.zip.infolist())
                if unpacked > MAX_FILE_BYTES:
                    raise DataFileError(f"{path}: its entries unpack to {unpacked} bytes, more "
                                        f"than the {MAX_FILE_BYTES} a {WHAT} can hold")
                contents = {k: npz[k] for k in npz.files}
        except DataFileError:
            raise
        except Exception as err:  # zipfile, format and decoding errors of a damaged file
            raise DataFileError(f"{path}: not a readable .npz data file ({err})") from err
    missing = [k for k in (*_ARRAYS, "meta") if k not in contents]
    if missing:
        raise DataFileError(f"{path}: missing arrays {missing}")
    meta = parse_json(str(contents["meta"]), DataFileError, f"{path}: meta is ")
    if not isinstance(meta, dict) or meta.get("schema_version") != SCHEMA_VERSION:
        version = meta.get("schema_version") if isinstance(meta, dict) else None
        raise DataFileError(f"{path}: schema_version {version!r}, expected {SCHEMA_VERSION}")
    arrays = {k: contents[k] for k in _ARRAYS}
    for k, dim in _ARRAYS.items():
        a = arrays[k]
        if a.dtype != np.float64:
            raise DataFileError(f"{path}: array {k} has dtype {a.dtype}, expected float64")
        if a.ndim != 3 or a.shape[2] != dim:
            raise DataFileError(f"{path}: array {k} has shape {a.shape}, expected (N, *, {dim})")
        if not np.isfinite(a).all():
            bad = np.argwhere(~np.isfinite(a))[0].tolist()
            raise DataFileError(f"{path}: array {k} holds non-finite values (first at {bad})")
    n, s1 = arrays["xf"].shape[:2]
    if n < 1 or s1 < 2:
        raise DataFileError(f"{path}: array xf has shape {arrays['xf'].shape}, expected "
                            "(N, S+1, 4) with N >= 1 trajectories of S >= 1 steps")
    expected = {"xf": (n, s1, 4), "xl": (n, s1, 4), "uf": (n, s1 - 1, 2), "ul": (n, s1 - 1, 2)}
    for k, shape in expected.items():
        if arrays[k].shape != shape:
            raise DataFileError(f"{path}: array {k} has shape {arrays[k].shape}, expected "
                                f"{shape} to match xf {arrays['xf'].shape}")
    file_world = check_meta(path, meta, n, s1 - 1)
    data = Interactions(**arrays, meta=meta)
    world = world or file_world
    _check_workspace(path, data, world)
    _check_dynamics(path, data, world)
    return data


def check_meta(path: Path, meta: dict, n: int, length: int) -> World:
    """Check every field of a file's meta (see the module docstring); returns the world it
    names (``World()`` when ``config.world`` is absent, as in files of the library API).

    Every number anywhere in meta must be finite (JSON admits NaN: a NaN dt once turned the
    dynamics check off, since every comparison with NaN is false). Raises DataFileError
    naming the file and the field.
    """
    def bad(field: str, value: object, expected: str) -> DataFileError:
        return DataFileError(f"{path}: meta field {field}={value!r}: expected {expected}")

    for field, value in json_floats(meta):
        if not np.isfinite(value):
            raise bad(field, value, "a finite number")
    for field, expected in (("seed", None), ("n", n), ("length", length)):
        value = meta.get(field)
        if value is None and field != "seed":
            continue  # written by generate; files built in memory may omit the counts
        if not _is_int(value) or value < 0 or (expected is not None and value != expected):
            what = "an integer >= 0" if expected is None else f"{expected}, as in the arrays"
            raise bad(field, value, what)
    dropped = meta.get("dropped", {})
    if not isinstance(dropped, dict) or not all(_is_int(v) and v >= 0
                                                for v in dropped.values()):
        raise bad("dropped", dropped, "a mapping of reasons to counts >= 0")
    config = meta.get("config", {})
    if not isinstance(config, dict):
        raise bad("config", config, "a mapping (the generating config)")
    for key, value in config.items():
        if not isinstance(value, dict):
            raise bad(f"config.{key}", value, "a mapping")
    if "world" not in config:
        return World()
    from omegaconf.errors import OmegaConfBaseException

    try:
        world = frozen.compose(World, config["world"])
        world.check("config.world")
        return world
    except OmegaConfBaseException as err:
        where = getattr(err, "full_key", None) or getattr(err, "key", None) or ""
        first = str(err).strip().splitlines()[0]
        raise DataFileError(f"{path}: meta field config.world.{where}: {first}") from None
    except ConfigError as err:
        raise DataFileError(f"{path}: meta field {err}") from None


def world_of(data: Interactions) -> World:
    """The world of a loaded file (checked by ``check_meta``; ``World()`` without one)."""
    world = data.meta.get("config", {}).get("world")
    return frozen.compose(World, world) if world is not None else World()


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _check_workspace(path: Path, data: Interactions, world: World) -> None:
    """Every position of both robots in the box and clear of the obstacles."""
    for robot in ("f", "l"):
        x = getattr(data, f"x{robot}")
        ok = world.is_valid_xy(x[..., 0], x[..., 1])
        if not ok.all():
            i, k = np.argwhere(~ok)[0]
            raise DataFileError(f"{path}: x{robot}[{i}, {k}] at position "
                                f"{x[i, k, :2].round(6).tolist()} lies outside the workspace "
                                "(out of the box or inside an obstacle with its margin)")


def _check_dynamics(path: Path, data: Interactions, world: World) -> None:
    for robot in ("f", "l"):
        x, u = getattr(data, f"x{robot}"), getattr(data, f"u{robot}")
        norm_err = np.abs(np.hypot(x[:, 0, 2], x[:, 0, 3]) - 1.0)
        if norm_err.max() > DYNAMICS_TOL:
            i = int(np.argmax(norm_err))
            raise DataFileError(f"{path}: x{robot}[{i}, 0] heading is not a unit vector")
        err = np.abs(world.step(x[:, :-1], u) - x[:, 1:]).max(axis=-1)
        if err.max() > DYNAMICS_TOL:
            i, k = np.argwhere(err > DYNAMICS_TOL)[0]  # the first broken transition
            raise DataFileError(
                f"{path}: transition {k} of trajectory {i} breaks the unicycle dynamics "
                f"(x{robot}[{i}, {k + 1}] is off by {err[i, k]:.2e} > {DYNAMICS_TOL:g})")


TEST_FRACTION = 0.2
MIN_TRAJECTORIES = 3  # the fewest whose test set, round(0.2 N), is not empty


def split(data: Interactions, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices (train, test) of the paper's 80/20 protocol at data size ``n``.

    The test set is the same for every model: 20% of the file's trajectories chosen by the
    file's own seed. A model "at n" trains on round(0.8 n) trajectories drawn by ``seed`` from
    the other 80% (all of them when n is the file's size). Raises SplitError if n exceeds it
    or the test set is empty (fewer than ``MIN_TRAJECTORIES``).
    """
    total = data.n
    if not 0 < n <= total:
        raise SplitError(f"train.n={n}: expected 1..{total}, the trajectories in the data file")
    n_test = round(TEST_FRACTION * total)
    if n_test == 0:
        raise SplitError(f"the data file holds {total} trajectories: its test set (20%) is "
                         f"empty, nothing to measure a model on; it needs at least "
                         f"{MIN_TRAJECTORIES}")
    order = np.random.default_rng([int(data.meta.get("seed", 0)), 2024]).permutation(total)
    test, pool = np.sort(order[:n_test]), order[n_test:]
    n_train = min(round((1 - TEST_FRACTION) * n), len(pool))
    if n_train == len(pool):
        return np.sort(pool), test
    train = np.random.default_rng([int(seed), 7]).choice(pool, n_train, replace=False)
    return np.sort(train), test
