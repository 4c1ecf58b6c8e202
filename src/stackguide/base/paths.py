"""Where the project's files are: the config folder, and the layout of output folders."""

from __future__ import annotations

import sys
from pathlib import Path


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
