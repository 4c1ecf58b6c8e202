"""Where the project's files are: the config folder, and the layout of output folders.

A trained model lives in ``<models dir>/<learner>/n<N>/s<seed>/`` (``model_folder``); the YAML
that must spell it for Hydra and DVC (conf/train.yaml's ``out``, dvc.yaml's model deps) is
checked against this module by tests/test_paths.py.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

_SIZE, _SEED = re.compile(r"n(\d+)"), re.compile(r"s(\d+)")


def model_folder(root: str | Path, learner: str, n: int, seed: int) -> Path:
    """The folder of the model of ``learner`` trained on N = ``n`` with ``seed``."""
    return Path(root) / learner / f"n{n}" / f"s{seed}"


MODEL_FOLDERS = "{learner}/n*/s*"  # the glob of model_folder's folders under a root


def parse_model_folder(folder: Path) -> tuple[str, int, int] | None:
    """(learner, N, seed) of a folder laid out as ``model_folder`` lays it out, else None."""
    n, seed = _SIZE.fullmatch(folder.parent.name), _SEED.fullmatch(folder.name)
    if n is None or seed is None:
        return None
    return folder.parents[1].name, int(n[1]), int(seed[1])


def _conf_dir() -> Path:
    """conf/ of the checkout the running stage script lives in (stages/<name>.py), else the
    one beside this package's sources."""
    main_file = getattr(sys.modules.get("__main__"), "__file__", None)
    if main_file:
        candidate = Path(main_file).resolve().parents[1] / "conf"
        if candidate.is_dir():
            return candidate
    return Path(__file__).resolve().parents[3] / "conf"


CONF_DIR = _conf_dir()
