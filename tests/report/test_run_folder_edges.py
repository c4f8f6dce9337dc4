"""The report of unusual but legitimate run folders, built from a copy of the shipped run
(report/results/run_ankle2d, never edited in place): a resumed run whose result.json is from an earlier
stop, a stopped run whose seed is only in run.json, a ledger with no trials, and a damaged ledger whose
done trials carry no finite cost."""
from __future__ import annotations

import json
import shutil
import sqlite3
from pathlib import Path

import pytest

from report_markdown import run_rows
from simreal.cli.main import main as simreal_main
from simreal.report.posterior import rebuild
from simreal.report.run_data import load_run
from simreal.report.table import run_table

SHIPPED = Path(__file__).parents[2] / "report" / "results" / "run_ankle2d"


def _copy(tmp_path: Path, keep: int | None = None, sql: tuple[str, ...] = ()) -> Path:
    """A copy of the shipped run folder (ledger, study, result), its ledger cut to the first `keep` trials."""
    out = tmp_path / "run"
    out.mkdir()
    for name in ("ledger.sqlite", "study.toml", "result.json"):
        shutil.copy(SHIPPED / name, out / name)
    db = sqlite3.connect(out / "ledger.sqlite")
    if keep is not None:
        db.execute("DELETE FROM trials WHERE seq > ?", (keep,))
    for statement in sql:
        db.execute(statement)
    db.commit()
    db.close()
    return out


def _rows(run_dir: Path) -> dict[str, str]:
    return dict(run_table(load_run(run_dir), None))


def test_a_result_from_an_earlier_stop_is_not_shown_as_the_runs(tmp_path: Path, capsys) -> None:
    """Stopped by the operator after 20 results, resumed, killed hard after 30: result.json is the first
    stop's. Its stopping reason and recommendation are not the run's: the report says so and recommends
    from the ledger."""
    out = _copy(tmp_path, keep=30)
    result = json.loads((out / "result.json").read_text())
    stale_rec = {"params": {"ankle_tilt.p": 1.4, "ankle_tilt.d": 0.29}, "predicted_cost": 99.0,
                 "predicted_std": 9.0}
    result.update(stopped_by="stopped by the operator", iterations=20, recommendation=stale_rec)
    (out / "result.json").write_text(json.dumps(result))
    assert simreal_main(["report", str(out), "--no-walks"]) == 0
    capsys.readouterr()
    report = (out / "report.md").read_text()
    rows = run_rows(report)
    assert rows["iterations (results told)"] == "30"
    assert not rows["stopped by"].startswith("stopped by the operator")
    assert "20" in rows["stopped by"] and "30" in rows["stopped by"]  # from which stop, against the ledger
    assert "1.4" not in rows["recommended"] and "99" not in rows["predicted J_real there"]
    summary = json.loads((out / "report.json").read_text())
    assert summary["recommendation"]["params"] != stale_rec["params"]
    assert summary["recommendation"]["params"] == dict(zip(("ankle_tilt.p", "ankle_tilt.d"),
                                                           summary["history"][-1]["x"]))


def test_a_result_that_matches_the_ledger_is_used(tmp_path: Path) -> None:
    out = _copy(tmp_path)
    rows = _rows(out)
    assert rows["stopped by"] == "entropy"
    assert load_run(out).result["recommendation"] == json.loads((SHIPPED / "result.json").read_text())["recommendation"]


def test_a_stopped_run_rebuilds_with_its_own_seed(tmp_path: Path) -> None:
    """Killed before result.json: the seed (which the recommendation's random starts depend on) is in run.json."""
    out = _copy(tmp_path, keep=10)
    (out / "result.json").unlink()
    (out / "run.json").write_text(json.dumps({"seed": 3, "sequential": False, "sim_workers": 2, "jobs": 1,
                                              "function_delay": [0.2, 1.0]}))
    run = load_run(out)
    assert run.seed == 3
    assert rebuild(run).seed == 3


def test_an_empty_ledger_says_what_is_missing(tmp_path: Path, capsys) -> None:
    out = _copy(tmp_path, keep=0)
    (out / "result.json").unlink()
    assert simreal_main(["report", str(out), "--no-walks"]) == 0
    capsys.readouterr()
    report = (out / "report.md").read_text()
    for heading in ("## Posterior of the real cost", "## Entropy criterion", "## Trials and the recommendation"):
        body = report.split(heading, 1)[1].split("\n## ", 1)[0].strip()
        assert body, f"{heading} is empty"
        assert "no trial" in body.lower() or "no result" in body.lower(), body
    assert "`meta`" not in report  # the ledger is not an old one without decision records: it is empty


@pytest.mark.parametrize("bad", ["NULL", "'NaN'", "'inf'"])
def test_done_trials_without_a_finite_cost_are_named_not_a_traceback(tmp_path: Path, capsys, bad: str) -> None:
    out = _copy(tmp_path, keep=12, sql=(f"UPDATE trials SET cost = {bad} WHERE seq IN (2, 3)",))
    (out / "result.json").unlink()
    query = "SELECT trial_id FROM trials WHERE seq IN (2, 3)"
    ids = [r[0] for r in sqlite3.connect(out / "ledger.sqlite").execute(query)]
    code = simreal_main(["report", str(out), "--no-walks"])
    err = capsys.readouterr().err
    assert code == 0, err
    rows = run_rows((out / "report.md").read_text())
    assert rows["iterations (results told)"] == "10"
    assert rows["sim trials done"].split()[0] == "10"  # the told ones; the two others named apart
    assert "2" in rows["sim trials done"].split(" ", 1)[1]
    assert all(i in rows["done trials without a finite cost or gains (not told)"] for i in ids)


def test_a_recommendation_outside_the_safe_set_is_flagged(tmp_path: Path, capsys) -> None:
    """Every real trial fell (the safe start among them): no point of the robot's safe set passes the fall
    gate, so recommend() falls back to the whole box. The table must not present those gains as if the
    robot had walked safely near them."""
    out = _copy(tmp_path, sql=("UPDATE trials SET fell = 1, cost = 100.0 WHERE fidelity = 'real'",))
    (out / "result.json").unlink()
    assert simreal_main(["report", str(out), "--no-walks"]) == 0
    capsys.readouterr()
    rows = run_rows((out / "report.md").read_text())
    assert rows["falls in real trials"] == "12"
    assert rows["recommendation in the robot's safe set"].startswith("no")
    assert json.loads((out / "report.json").read_text())["recommendation"]["in_safe_set"] is False


def test_a_recommendation_inside_the_safe_set_says_so(tmp_path: Path, capsys) -> None:
    out = _copy(tmp_path, keep=80)
    (out / "result.json").unlink()
    assert simreal_main(["report", str(out), "--no-walks"]) == 0
    capsys.readouterr()
    rows = run_rows((out / "report.md").read_text())
    assert rows["recommendation in the robot's safe set"] == "yes"
