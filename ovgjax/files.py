"""Files that survive a crash, and reads that name the bad file.

Every file ovgjax writes goes through :func:`write_atomic`: the bytes go to a
temporary name beside the target, are flushed to disk, and the temporary is
renamed over the target, so a kill leaves either the old file or the new
one, never half of one. :func:`claim_folder` keeps a second process out of
a folder that one is writing. :func:`read_npz` opens an ``.npz`` written that way
and turns a truncated or damaged file into a ``ValueError`` that names it and
says what to do.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
import zlib
from pathlib import Path

import numpy as np


def write_atomic(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` (text is UTF-8) to ``path`` by temporary file, fsync and
    rename; on any failure the temporary is removed, and an OS error (a full
    disk) names ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as err:  # a full disk, a kill's KeyboardInterrupt: no temporary is left behind
        tmp.unlink(missing_ok=True)
        if isinstance(err, OSError) and err.filename in (None, str(tmp), tmp):
            raise OSError(err.errno, err.strerror, str(path)) from err  # named by the file it was writing
        raise
    return path


LOCK_NAME = ".ovgjax.lock"
_HELD: dict = {}  # folder -> its open lock file, of this process (a lock lasts while its file is open)


class FolderBusyError(RuntimeError):
    """Another process holds the folder (:func:`claim_folder`)."""


def claim_folder(folder: str | Path, command: str) -> Path:
    """Make ``folder`` this process's until it exits: one writer per folder.

    The claim is an exclusive ``flock`` on ``folder/.ovgjax.lock``, which
    also records who holds it; the system drops it when the process ends,
    however it ends, so a killed run leaves no stale claim. A folder this
    process holds already stays its own (one command after another in one
    Python session, a resumed run).

    Raises:
      FolderBusyError: naming the folder and the process that holds it.
    """
    import fcntl
    import time

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    key = folder.resolve()
    if key in _HELD:
        return folder
    f = open(folder / LOCK_NAME, "a+")
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.seek(0)
        holder = f.read().strip() or "another process"
        f.close()
        raise FolderBusyError(
            f"{folder} is being written by {holder}; wait for it to end or choose another --out"
        ) from None
    f.seek(0)
    f.truncate()
    f.write(f"pid {os.getpid()} ({command}, since {time.strftime('%Y-%m-%d %H:%M:%S')})\n")
    f.flush()
    _HELD[key] = f
    return folder


def _plain(x):
    """``x`` as JSON holds it: numpy numbers as Python ones, and NaN or
    infinite numbers as None (null), which JSON has no other spelling for."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, (str, type(None))):
        return x
    return _plain(float(x))  # other numbers (jax scalars)


def write_json(path: str | Path, doc) -> Path:
    """``doc`` as indented, valid JSON (a NaN or infinity becomes null), atomically."""
    return write_atomic(path, json.dumps(_plain(doc), indent=1, allow_nan=False) + "\n")


def write_npz(path: str | Path, arrays: dict, compressed: bool = False) -> Path:
    """``arrays`` as an ``.npz`` archive, atomically."""
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    return write_atomic(path, buf.getvalue())


def write_image(path: str | Path, image: np.ndarray) -> Path:
    """An image (BGR, as OpenCV draws) in the format of ``path``'s suffix, atomically."""
    import cv2

    path = Path(path)
    ok, encoded = cv2.imencode(path.suffix or ".png", image)
    if not ok:
        raise ValueError(f"{path}: OpenCV cannot encode an image of shape {image.shape} as {path.suffix}")
    return write_atomic(path, encoded.tobytes())


def unreadable(path: str | Path, err: OSError) -> ValueError:
    """The error for a file that exists but cannot be opened (permissions, a
    folder in its place): its name, the OS's reason and what to do, which is
    not to make the data again."""
    return ValueError(f"{path}: cannot be read ({err.strerror or err}); give the user running ovgjax read access to it")


def read_npz(path: str | Path, remedy: str) -> dict[str, np.ndarray]:
    """Every array of the ``.npz`` at ``path``, read in full.

    Raises:
      ValueError: naming ``path`` when it is missing, truncated or damaged,
        with ``remedy`` (what to do about it) appended, or unreadable.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: missing; {remedy}")
    try:
        with open(path, "rb") as f:
            head = f.read(4)
    except OSError as err:
        raise unreadable(path, err) from err
    if head != b"PK\x03\x04":  # a text file, or another format: NumPy would speak of pickles
        raise ValueError(f"{path}: not an .npz archive (NumPy's zip of arrays); {remedy}")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, KeyError) as err:
        raise ValueError(f"{path}: damaged or truncated ({type(err).__name__}: {err}); {remedy}") from err


def read_json(path: str | Path, remedy: str):
    """The JSON document at ``path``.

    Raises:
      ValueError: naming ``path`` when it is missing or not JSON, with ``remedy``.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: missing; {remedy}")
    try:
        text = path.read_text()
    except OSError as err:
        raise unreadable(path, err) from err
    try:
        return json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not valid JSON ({err}); {remedy}") from err
