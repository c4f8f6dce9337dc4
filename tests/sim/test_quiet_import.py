"""pybullet's import banner stays out of our commands' stderr; stderr itself still works after the import."""
from __future__ import annotations

import subprocess
import sys


def test_importing_the_plant_writes_no_banner_and_leaves_stderr_working():
    code = ("import sys; import simreal.workers.sim.pybullet_plant as m; assert m.p.connect(m.p.DIRECT) >= 0; "
            "print('after', file=sys.stderr)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stderr == "after\n", out.stderr  # not "pybullet build time: ...", and fd 2 restored
    raw = subprocess.run([sys.executable, "-c", "import pybullet"], capture_output=True, text=True, timeout=120)
    assert "pybullet build time" in raw.stderr, raw.stderr  # what the plain import writes (or this proves nothing)
