"""MJX, imported once for the package.

MuJoCo's ``mjx`` prints "Failed to import warp" (and the same for
``mujoco_warp``) at import when its optional Warp backend is not installed;
ovgjax runs MJX's JAX implementation, so those two lines are dropped and
anything else the import prints is passed on.
"""

import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()) as _printed:
    from mujoco import mjx

for _line in _printed.getvalue().splitlines():
    if not _line.startswith(("Failed to import warp:", "Failed to import mujoco_warp:")):
        print(_line)

__all__ = ["mjx"]
