"""pybullet, imported without its banner (see `_import_pybullet`)."""
from __future__ import annotations

import os
import sys

__all__ = ["pybullet"]


def _import_pybullet():
    """`import pybullet`, without the "pybullet build time: ..." line its C code writes to stderr on import:
    one line in every worker's and fake robot's output, and in every command's that walks, that tells a user
    nothing. A failing import still raises (the exception is Python's, not written to stderr here)."""
    sys.stderr.flush()
    saved, quiet = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(quiet, 2)
        import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(quiet)
    return pybullet


pybullet = _import_pybullet()
