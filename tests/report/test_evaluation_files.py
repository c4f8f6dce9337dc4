"""The report's evaluation walks kept in DIR/evaluation.json and DIR/evaluation_traces.npz: a file cut short
or garbled is walked again, not trusted and not a traceback. The walks here are stand-ins (`_walk` replaced),
so only the bookkeeping runs: no PyBullet."""
from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from simreal.report import evaluation

SCENARIO = SimpleNamespace(name="ankle2d", plane="pitch")
SETS = {"recommended": {"ankle_tilt.p": 0.5, "ankle_tilt.d": 0.1},
        "expert": {"ankle_tilt.p": 0.1, "ankle_tilt.d": 0.05}, "zero": {"ankle_tilt.p": 0.0, "ankle_tilt.d": 0.0}}


def _stand_in_walks(monkeypatch) -> list[int]:
    """Replace the walk on the fake robot by a fixed trace; returns the list the walks are counted in."""
    walked: list[int] = []

    def walk(job):
        _, params, seed = job
        walked.append(seed)
        t = np.arange(0.0, 2.0, 0.01)
        trace = {"t": t, "pitch": 0.01 * np.sin(t), "roll": 0 * t, "dev_pitch": 0.01 * np.cos(t), "dev_roll": 0 * t}
        cost = 20.0 + params["ankle_tilt.p"]
        return {"seed": seed, "cost": cost, "stability": cost - 0.1, "penalty": 0.1, "fell": False,
                "fall_reason": None, "distance_m": 0.6, "sim_seconds": 2.0, "trace": trace}

    monkeypatch.setattr(evaluation, "_walk", walk)
    return walked


def test_traces_cut_short_are_walked_again_not_a_traceback(tmp_path: Path, monkeypatch) -> None:
    walked = _stand_in_walks(monkeypatch)
    evaluation.evaluate_sets(tmp_path, SCENARIO, SETS, walks=2, jobs=1)
    assert len(walked) == 6 and set(evaluation.load_traces(tmp_path)) == set(SETS)
    assert not list(tmp_path.glob("*.tmp"))
    npz = tmp_path / "evaluation_traces.npz"
    npz.write_bytes(npz.read_bytes()[: npz.stat().st_size // 2])  # a crash while it was written
    evaluation.evaluate_sets(tmp_path, SCENARIO, SETS, walks=2, jobs=1)
    assert len(walked) == 12  # walked again, on the same seeds, for the phase plots
    assert set(evaluation.load_traces(tmp_path)) == set(SETS)
    npz.write_bytes(b"garbage")
    assert evaluation.load_traces(tmp_path) == {}  # the phase plots are left out, no BadZipFile


@pytest.mark.parametrize("text", [b"[1, 2]", b"\xff\xfe garbage", b'{"scenario": "ankle2d", "walks": 2, "sets": [1]}',
                                  b'{"scenario": "ankle2d", "walks": 2, "sets": {"recommended": {"params": 1}}}'],
                         ids=["list", "not-utf8", "sets-list", "params-number"])
def test_a_garbled_evaluation_json_is_walked_again(tmp_path: Path, monkeypatch, text: bytes) -> None:
    walked = _stand_in_walks(monkeypatch)
    evaluation.evaluate_sets(tmp_path, SCENARIO, SETS, walks=2, jobs=1)
    (tmp_path / "evaluation.json").write_bytes(text)
    got = evaluation.evaluate_sets(tmp_path, SCENARIO, SETS, walks=2, jobs=1)
    assert len(walked) == 12 and set(got["sets"]) == set(SETS)
    assert json.loads((tmp_path / "evaluation.json").read_text())["walks"] == 2
