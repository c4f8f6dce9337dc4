"""`simreal trials list|show|retry|abandon|export|backup|submit`: the operator's view of the ledger."""
from __future__ import annotations

import argparse
import csv
import datetime
import io
import json
import math
import sys

from simreal.broker.client import BrokerError, Client, TrialRecord
from simreal.broker.common_cli import add_connection
from simreal.protocol.messages import FIDELITIES, REQUESTS, STATES, ProtocolError, validate
from simreal.protocol.params_text import format_params, parse_params
from simreal.protocol.records import RECORD_FIELDS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    p = sub.add_parser("list", help="list trials")
    p.add_argument("--study")
    p.add_argument("--state", choices=STATES)
    p.add_argument("--json", action="store_true")
    p = sub.add_parser("show", help="show one trial with its attempts and reasons")
    p.add_argument("trial_id")
    p.add_argument("--json", action="store_true")
    for name, text in (("retry", "queue an interrupted, failed or abandoned trial again"),
                       ("abandon", "give a trial up")):
        p = sub.add_parser(name, help=text)
        p.add_argument("trial_id")
        if name == "abandon":
            p.add_argument("--reason")
    p = sub.add_parser("export", help="export trials as CSV or JSON")
    p.add_argument("--study")
    p.add_argument("--state", choices=STATES)
    p.add_argument("--format", choices=("csv", "json"), default="csv")
    p.add_argument("--output", "-o", help="file to write (default stdout)")
    p = sub.add_parser("backup", help="copy the ledger (--ledger PATH) to DEST while its broker runs, e.g. for a "
                       "report: a plain copy of the file misses the commits still in its -wal file")
    p.add_argument("dest", metavar="DEST")
    p = sub.add_parser("submit", help="submit one trial by hand")
    p.add_argument("--study", required=True)
    p.add_argument("--fidelity", choices=FIDELITIES, required=True)
    p.add_argument("--params", required=True, type=parse_params_arg, help="k=v,k=v,...")
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--priority", type=int, default=0)
    p.add_argument("--trial-id")
    p.add_argument("--wait", action="store_true", help="wait for the result and print it")
    p.add_argument("--json", action="store_true")
    for name, p in sub.choices.items():
        add_connection(p)
        if name in ("list", "show", "export", "backup"):
            p.add_argument("--ledger", metavar="PATH", required=name == "backup",
                           help="read this ledger file directly (read-only) instead of asking the broker")


def parse_params_arg(text: str) -> dict[str, float]:
    """argparse's type for --params: protocol.params_text's parser, and at least one parameter."""
    try:
        params = parse_params(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e).removeprefix("--params: ")) from None
    if not params:
        raise argparse.ArgumentTypeError("no parameters given")
    return params


# the columns of `trials list`; ATTEMPTS counts every attempt, one handed back unstarted too (`trials show` says which)
LIST_HEAD = f"{'TRIAL':22} {'STUDY':16} {'FIDEL':5} {'STATE':11} {'ATTEMPTS':>8} {'COST':>12} PARAMETERS"


def _line(r: TrialRecord) -> str:
    params = format_params(r.params)
    cost = "" if r.cost is None else f"{r.cost:.6g}"
    return f"{r.trial_id:22} {r.study:16} {r.fidelity:5} {r.state:11} {len(r.attempts):>8} {cost:>12} {params}"


def _when(t: float | None) -> str:
    """A ledger time (Unix seconds) as this machine's local time, to the millisecond; `-` for none."""
    if t is None:
        return "-"
    return datetime.datetime.fromtimestamp(t).astimezone().isoformat(sep=" ", timespec="milliseconds")


def _show(r: TrialRecord) -> str:
    lines = [f"{k}: {_when(getattr(r, k)) if k in ('created', 'finished') else getattr(r, k)}"
             for k in RECORD_FIELDS if k not in ("attempts", "reasons")]
    lines.append("attempts:")
    lines += [f"  {a['attempt']}: {a['worker']} started {_when(a['started'])} ended {_when(a['ended'])} "
              f"{a['outcome'] or 'running'}" for a in r.attempts]
    lines.append("reasons:")
    lines += [f"  {reason}" for reason in r.reasons]
    return "\n".join(lines)


def strict_json(value: object) -> str:
    """JSON that strict parsers (jq, JavaScript) take: a non-finite float, which the free-form maps
    `components` and `meta` may hold, is null (Python's json writes NaN and Infinity, which they refuse)."""
    return json.dumps(_finite(value), indent=1, allow_nan=False)


def _finite(value: object) -> object:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def export(records: list[TrialRecord], fmt: str) -> str:
    if fmt == "json":
        return strict_json([r.to_dict() for r in records])
    names = list(dict.fromkeys(k for r in records for k in r.params))  # the study's order: K_P before K_D
    comps = sorted({k for r in records for k in (r.components or {})})
    out = io.StringIO()
    writer = csv.writer(out)
    head = ["trial_id", "study", "fidelity", "state", "attempts", "repeats", "seed", "priority", "cost", "fell",
            "created", "finished", "duration"]
    writer.writerow(head + names + [f"component.{c}" for c in comps] + ["costs", "reasons"])
    for r in records:
        row = [r.trial_id, r.study, r.fidelity, r.state, len(r.attempts), r.repeats, r.seed, r.priority, r.cost,
               r.fell, r.created, r.finished, r.duration]
        row += [r.params.get(k) for k in names] + [(r.components or {}).get(c) for c in comps]
        row += [json.dumps(r.costs), json.dumps(r.reasons)]
        writer.writerow(row)
    return out.getvalue()


class LedgerReader:
    """The read side of `Client`, served from a ledger file: for post-mortems with no broker running."""

    def __init__(self, path: str) -> None:
        import sqlite3
        from simreal.broker.ledger import read_ledger
        try:
            studies, trials = read_ledger(path)
        except (OSError, sqlite3.DatabaseError) as exc:
            raise BrokerError("ledger", f"cannot read ledger {path}: {exc}") from None
        self._records = [TrialRecord.from_dict(t.record()) for t in trials]
        self._studies = sorted(studies)

    def studies(self) -> list[str]:
        return self._studies

    def trials(self, study: str | None = None, state: str | None = None) -> list[TrialRecord]:
        return [r for r in self._records if study in (None, r.study) and state in (None, r.state)]

    def get(self, trial_id: str) -> TrialRecord:
        for record in self._records:
            if record.trial_id == trial_id:
                return record
        raise BrokerError("unknown_trial", f"unknown trial {trial_id!r}")


def _request_of(args: argparse.Namespace) -> tuple[str, dict] | None:
    """The request the command will send (its fields from the command line), to check before connecting."""
    if args.action == "submit":
        return "submit", {"study": args.study, "fidelity": args.fidelity, "params": args.params,
                          "repeats": args.repeats, "seed": args.seed, "priority": args.priority,
                          "trial_id": args.trial_id or "t"}  # None: the client makes a valid one
    if args.action in ("show", "retry"):
        return {"show": "get"}.get(args.action, args.action), {"trial_id": args.trial_id}
    if args.action == "abandon":
        return "abandon", {"trial_id": args.trial_id, "reason": args.reason}
    if args.action in ("list", "export") and args.study is not None:
        return "trials", {"study": args.study}
    return None


def run(args: argparse.Namespace) -> int:
    # Values the protocol refuses (a NaN parameter, --repeats 0, a trial id with '/') are usage errors,
    # as argparse's own (exit 2), found before anything is sent.
    checked = _request_of(args)
    if checked is not None:
        op, fields = checked
        try:
            validate(REQUESTS[op], {"v": 1, **fields}, op)
        except ProtocolError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    if args.action == "backup":
        return _backup(args.ledger, args.dest)
    try:
        if getattr(args, "ledger", None):
            return _run(LedgerReader(args.ledger), args)
        with Client(args.connect, args.zenoh_config, timeout=args.timeout) as c:
            return _run(c, args)
    except (BrokerError, ProtocolError) as exc:  # ProtocolError here: a reply that is not the broker's
        print(f"error: {exc}", file=sys.stderr)
        return 1


def _backup(path: str, dest: str) -> int:
    import sqlite3

    from simreal.broker.ledger import copy_ledger

    try:
        trials = copy_ledger(path, dest)
    except (OSError, ValueError, sqlite3.DatabaseError) as exc:
        print(f"error: cannot copy ledger {path}: {exc}", file=sys.stderr)
        return 1
    print(f"ledger {path} copied to {dest} ({trials} trials)")
    return 0


def _trials(c: Client | LedgerReader, args: argparse.Namespace) -> list[TrialRecord]:
    """The trials `list` and `export` show; an unknown --study is an error: "no trials" for a mistyped name
    would read as a study that has not run."""
    records = c.trials(args.study, args.state)
    if not records and args.study is not None:
        studies = c.studies()
        if args.study not in studies:
            raise BrokerError("unknown_study", f"unknown study {args.study!r}; the ledger holds "
                                               f"{', '.join(studies) or 'no study'}")
    return records


def _run(c: Client | LedgerReader, args: argparse.Namespace) -> int:
    if args.action == "list":
        records = _trials(c, args)
        if args.json:
            print(strict_json([r.to_dict() for r in records]))
        else:
            print("\n".join([LIST_HEAD] + [_line(r) for r in records]) if records else "no trials")
    elif args.action == "show":
        record = c.get(args.trial_id)
        print(strict_json(record.to_dict()) if args.json else _show(record))
    elif args.action == "retry":
        c.retry(args.trial_id)
        print(f"trial {args.trial_id} queued again")
    elif args.action == "abandon":
        c.abandon(args.trial_id, args.reason)
        print(f"trial {args.trial_id} abandoned")
    elif args.action == "export":
        text = export(_trials(c, args), args.format)
        if args.output:
            with open(args.output, "w", encoding="utf-8", newline="") as fh:
                fh.write(text)
        else:
            sys.stdout.write(text)
    elif args.action == "submit":
        tid = c.submit(args.study, args.fidelity, args.params, args.repeats, args.seed, args.priority, args.trial_id)
        if not args.wait:
            print(json.dumps({"trial_id": tid}) if args.json else tid)
            return 0
        # The wait may be long (a real trial waits for the robot) and Ctrl-C ends the wait, not the trial: the
        # operator needs its id now, not only with its result.
        print(f"trial {tid} submitted; waiting for its result (Ctrl-C stops waiting, the trial stays)",
              file=sys.stderr, flush=True)
        try:
            record = c.wait(tid)
        except KeyboardInterrupt:
            print(f"stopped waiting; trial {tid} was not finished and goes on (queued or running): "
                  f"`simreal trials abandon {tid}` gives it up", file=sys.stderr)
            return 130
        print(strict_json(record.to_dict()) if args.json else _show(record))
        return 0 if record.state == "done" else 1
    return 0
