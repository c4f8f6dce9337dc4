"""The operator commands against a real broker: status, trials list/show/export/submit."""
from __future__ import annotations

import argparse
import csv
import io
import json
import re

import pytest

from broker_cluster import STUDY
from simreal.broker.processes import wait_workers
from simreal.broker.trials_cli import parse_params_arg

pytestmark = pytest.mark.slow


def test_status_list_show_export_and_submit(cluster):
    cluster.start_broker()
    cluster.worker("--name", "fw-1")
    ep = ["--connect", cluster.endpoint]
    with cluster.client() as c:
        c.create_study("s", STUDY)
        wait_workers(c, 1)
        tids = [c.submit("s", "sim", {"x1": x}, repeats=2, seed=7) for x in (0.25, 0.75)]
        for tid in tids:
            c.wait(tid, timeout=10)

    out = cluster.cli("trials", "submit", "--study", "s", "--fidelity", "sim", "--params", "x1=0.5", "--wait",
                      "--json", *ep)
    assert out.returncode == 0, out.stderr
    record = json.loads(out.stdout)
    assert record["state"] == "done" and record["params"] == {"x1": 0.5}

    status = json.loads(cluster.cli("status", "--json", *ep).stdout)
    assert status["counts"] == {"s": {"done": 3}}
    assert [(w["name"], w["fidelity"], w["alive"]) for w in status["workers"]] == [("fw-1", "sim", True)]
    text = cluster.cli("status", *ep).stdout
    assert "fw-1" in text and "done" in text

    listing = cluster.cli("trials", "list", "--study", "s", *ep).stdout
    assert all(t in listing for t in tids)
    head, first = listing.splitlines()[:2]  # the columns are named, and line up with the rows
    assert head.split() == ["TRIAL", "STUDY", "FIDEL", "STATE", "ATTEMPTS", "COST", "PARAMETERS"], head
    assert first.index(" done ") == head.index(" STATE") and first.split()[4] == "1", (head, first)
    shown = cluster.cli("trials", "show", tids[0], *ep).stdout
    assert "attempts:" in shown and "fw-1" in shown
    # times as local dates, not Unix seconds: "created: 2026-12-22 09:18:35.810+00:00"
    assert re.search(r"^created: \d{4}-\d\d-\d\d \d\d:\d\d:\d\d\.\d{3}[+-]\d\d:\d\d$", shown, re.M), shown
    assert re.search(r"fw-1 started \d{4}-\d\d-\d\d [\d:.]+[+-][\d:]+ ended \d{4}-", shown), shown

    rows = list(csv.DictReader(io.StringIO(cluster.cli("trials", "export", "--format", "csv", *ep).stdout)))
    assert len(rows) == 3 and {r["state"] for r in rows} == {"done"}
    assert float(rows[0]["x1"]) == 0.25 and rows[0]["repeats"] == "2" and rows[0]["seed"] == "7"
    assert json.loads(rows[0]["costs"]) == [pytest.approx(float(rows[0]["cost"]))] * 2
    exported = json.loads(cluster.cli("trials", "export", "--format", "json", *ep).stdout)
    assert [r["trial_id"] for r in exported[:2]] == tids

    bad = cluster.cli("trials", "submit", "--study", "s", "--fidelity", "sim", "--params", "x1=2", *ep)
    assert bad.returncode == 1 and "outside the study's bounds" in bad.stderr
    bad = cluster.cli("trials", "show", "nope", *ep)
    assert bad.returncode == 1 and "unknown trial 'nope'" in bad.stderr


@pytest.mark.parametrize("text, why", [("kp", "'kp' is not NAME=VALUE"), ("kp=abc", "kp='abc' is not a number"),
                                       (",", "no parameters given"), ("=1", "'=1' is not NAME=VALUE"),
                                       ("kp=1,kp=2", "kp given twice")])
def test_params_parse_or_explain(text, why):
    assert parse_params_arg("kp=1.5, kd=-2") == {"kp": 1.5, "kd": -2.0}
    with pytest.raises(argparse.ArgumentTypeError) as e:
        parse_params_arg(text)
    assert str(e.value) == why


def test_list_show_and_export_read_a_ledger_file_without_a_broker(cluster):
    cluster.start_broker()
    cluster.worker()
    with cluster.client() as c:
        c.create_study("s", STUDY)
        tid = c.submit("s", "sim", {"x1": 0.5})
        c.wait(tid, timeout=10)
        c.submit("s", "real", {"x1": 0.5})  # no robot: stays queued
    cluster.broker.kill()
    cluster.broker.wait()
    listing = cluster.cli("trials", "list", "--ledger", cluster.ledger, "--state", "queued")
    assert listing.returncode == 0 and tid not in listing.stdout and "queued" in listing.stdout
    shown = json.loads(cluster.cli("trials", "show", tid, "--ledger", cluster.ledger, "--json").stdout)
    assert shown["state"] == "done" and shown["attempts"][0]["outcome"] == "done"
    exported = json.loads(cluster.cli("trials", "export", "--format", "json", "--ledger", cluster.ledger).stdout)
    assert [r["state"] for r in exported] == ["done", "queued"]
    missing = cluster.cli("trials", "list", "--ledger", str(cluster.tmp / "none.sqlite"))
    assert missing.returncode == 1 and "no ledger at" in missing.stderr


@pytest.mark.parametrize("args, why", [
    (["submit", "--study", "s", "--fidelity", "sim", "--params", "x1=nan"], "submit.params.x1: nan is not finite"),
    (["submit", "--study", "s", "--fidelity", "sim", "--params", "x1=0.5", "--repeats", "0"],
     "submit.repeats: 0 is outside [1, 100000]"),
    (["submit", "--study", "s", "--fidelity", "sim", "--params", "x1=0.5", "--trial-id", "a/b"],
     "submit.trial_id: expected a name"),
    (["submit", "--study", "no study", "--fidelity", "sim", "--params", "x1=0.5"], "submit.study: expected a name"),
    (["retry", "a/b"], "retry.trial_id: expected a name"),
    (["abandon", "a b", "--reason", "x"], "abandon.trial_id: expected a name"),
])
def test_arguments_the_protocol_refuses_are_usage_errors_not_tracebacks(cluster, args, why):
    cluster.start_broker()
    with cluster.client() as c:
        c.create_study("s", STUDY)
    out = cluster.cli("trials", *args, "--connect", cluster.endpoint)
    assert out.returncode == 2 and "Traceback" not in out.stderr, out.stderr
    assert out.stderr.startswith(f"error: {why}"), out.stderr
    assert cluster.rows("SELECT COUNT(*) FROM trials") == [(0,)]
