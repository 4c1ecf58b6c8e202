"""The error bounds a learned lead planner keeps around its predictions of the follower: the
radius r_k [m] of its k-step position error, k = 1..H, at miscoverage ``delta``, as the stage
`calibrate` writes them (``<out>/bounds.json``: ``{"delta": d, "radius_m": [r_1, ..., r_H]}``,
``analysis.conformal``). Read and checked here, below the planners and their configs, so that
a bad file stops a stage before any work."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stackguide.base.errors import DataFileError
from stackguide.base.io import parse_json, read_input

BOUNDS_FILE = "bounds.json"
BOUNDS_FIELDS = ("delta", "radius_m")
MAX_BOUNDS_BYTES = 1 << 20


@dataclass(frozen=True)
class Bounds:
    """A checked bounds.json: the miscoverage level and the radius (m) of each k = 1..H."""

    delta: float
    radius_m: tuple[float, ...]
    path: Path

    @property
    def horizon(self) -> int:
        return len(self.radius_m)


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def load_bounds(path: str | Path, horizon: int | None = None) -> Bounds:
    """The bounds of ``path`` (a bounds.json, or the calibrate folder holding one), checked:
    a JSON object with exactly ``delta`` (a number in (0, 1)) and ``radius_m`` (a non-empty
    list of finite numbers >= 0 [m], of length ``horizon`` when given). DataFileError naming
    the file and the field otherwise."""
    path = Path(path)
    if path.is_dir():
        path = path / BOUNDS_FILE
    text = read_input(path, MAX_BOUNDS_BYTES, DataFileError, BOUNDS_FILE)
    record = parse_json(text, DataFileError, f"{path}: ", constants=False)
    if not isinstance(record, dict):
        raise DataFileError(f"{path}: a {type(record).__name__}, expected an object with "
                            f"fields {', '.join(BOUNDS_FIELDS)}")
    unknown = sorted(set(record) - set(BOUNDS_FIELDS))
    missing = [k for k in BOUNDS_FIELDS if k not in record]
    if unknown or missing:
        what = f"unknown fields {unknown}" if unknown else f"missing field {missing[0]}"
        raise DataFileError(f"{path}: {what} (a bounds file holds {', '.join(BOUNDS_FIELDS)})")
    delta = record["delta"]
    if not _number(delta) or not 0 < delta < 1:
        raise DataFileError(f"{path}: field delta={delta!r}: expected a miscoverage level in "
                            "(0, 1)")
    radius = record["radius_m"]
    if not isinstance(radius, list) or not radius:
        raise DataFileError(f"{path}: field radius_m={radius!r}: expected a non-empty list of "
                            "radii [m], one per prediction step")
    for k, r in enumerate(radius):
        if not _number(r) or r < 0:
            raise DataFileError(f"{path}: field radius_m[{k}]={r!r}: expected a finite radius "
                                ">= 0 [m]")
    if horizon is not None and len(radius) != horizon:
        raise DataFileError(f"{path}: field radius_m has {len(radius)} radii, expected "
                            f"{horizon} (one per step of the planner's horizon)")
    return Bounds(float(delta), tuple(float(r) for r in radius), path)
