"""`simreal trials list|show --json` and `export --format json` print JSON that strict parsers take: the free-form
maps (`components`, `meta`) may hold NaN or ±inf, which Python's json wrote as NaN and Infinity (jq and
JavaScript refuse the whole output); they come out as null. A copy of the shipped run's ledger, no broker."""
from __future__ import annotations

import json
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

SHIPPED = Path(__file__).parents[2] / "report" / "results" / "run_ankle2d" / "ledger.sqlite"


def _strict(text: str):
    def refuse(constant: str):
        raise ValueError(f"not JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


def _trials(*args: str) -> str:
    out = subprocess.run([sys.executable, "-m", "simreal.cli", "trials", *args], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_non_finite_numbers_in_a_trials_maps_are_null_in_json_output(tmp_path):
    ledger = tmp_path / "ledger.sqlite"
    shutil.copy(SHIPPED, ledger)
    db = sqlite3.connect(ledger)
    trial_id, components, meta = db.execute("SELECT trial_id, components, meta FROM trials WHERE state = 'done' "
                                            "ORDER BY seq LIMIT 1").fetchone()
    components, meta = json.loads(components), json.loads(meta)
    components["sim_seconds"], meta["delta_h"] = float("nan"), float("inf")
    db.execute("UPDATE trials SET components = ?, meta = ? WHERE trial_id = ?",
               (json.dumps(components), json.dumps(meta), trial_id))
    db.commit()
    db.close()

    shown = _strict(_trials("show", trial_id, "--json", "--ledger", str(ledger)))
    assert shown["components"]["sim_seconds"] is None and shown["meta"]["delta_h"] is None
    assert shown["cost"] is not None and shown["components"]["stability"] == components["stability"]
    listed = {r["trial_id"]: r for r in _strict(_trials("list", "--json", "--ledger", str(ledger)))}
    exported = {r["trial_id"]: r for r in _strict(_trials("export", "--format", "json", "--ledger", str(ledger)))}
    for records in (listed, exported):
        assert records[trial_id]["components"]["sim_seconds"] is None
        assert records[trial_id]["meta"]["delta_h"] is None
        assert records[trial_id]["params"] == shown["params"]
