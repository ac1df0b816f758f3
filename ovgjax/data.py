"""Where the project's shipped tables live (``data/`` at the repository root).

Set ``OVGJAX_DATA`` to read them from another folder.
"""

from __future__ import annotations

import json
import os
from functools import lru_cache
from pathlib import Path
from typing import Any


def data_dir() -> Path:
    """The folder holding ovgjax's tables."""
    env = os.environ.get("OVGJAX_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[1] / "data"


@lru_cache(maxsize=None)
def load_table(name: str) -> dict[str, Any]:
    """Parse ``data/<name>`` (JSON); a clear error names a missing or bad file."""
    path = data_dir() / name
    if not path.is_file():
        raise FileNotFoundError(f"ovgjax data table {path} is missing (set OVGJAX_DATA to the folder that holds it)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from err
