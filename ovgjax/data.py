"""Where the project's shipped tables live (``data/`` at the repository root).

Set ``OVGJAX_DATA`` to a folder of tables of your own: each table found there
is read from there, the others from the shipped folder.
"""

from __future__ import annotations

import json
import os
from functools import lru_cache
from pathlib import Path
from typing import Any


class DataTableError(FileNotFoundError):
    """A data table, or the ``OVGJAX_DATA`` folder, that is not there (the
    command prints it in one line)."""


SHIPPED = Path(__file__).resolve().parents[1] / "data"


def data_dir() -> Path:
    """The folder tables are written to by default: ``OVGJAX_DATA`` where set,
    else the shipped one."""
    env = os.environ.get("OVGJAX_DATA")
    return Path(env) if env else SHIPPED


def data_path(name: str) -> Path:
    """Where table ``name`` is read from: ``OVGJAX_DATA`` where it holds it,
    else the shipped folder.

    Raises:
      DataTableError: ``OVGJAX_DATA`` names no folder, or the table is in neither.
    """
    env = os.environ.get("OVGJAX_DATA")
    if env:
        if not Path(env).is_dir():
            raise DataTableError(f"OVGJAX_DATA={env}: no such folder (point it at a folder of data tables)")
        if (Path(env) / name).is_file():
            return Path(env) / name
    path = SHIPPED / name
    if not path.is_file():
        where = f"{env} (OVGJAX_DATA) nor in {SHIPPED}" if env else str(SHIPPED)
        raise DataTableError(f"ovgjax data table {name} is missing: not in {where}")
    return path


@lru_cache(maxsize=None)
def load_table(name: str) -> dict[str, Any]:
    """Parse table ``name`` (JSON, from ``data_path``); a clear error names a missing or bad file."""
    path = data_path(name)
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from err
