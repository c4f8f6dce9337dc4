"""The live progress display of `simreal run`: one screen redrawn in place on a terminal, one line per
update elsewhere (a log file, CI)."""
from __future__ import annotations

import logging
import sys
import time
from typing import TextIO

from simreal.optimizer.daemon import Snapshot

log = logging.getLogger("simreal.progress")

STATES = ("queued", "running", "done", "failed", "interrupted", "abandoned")


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "?"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def _elapsed(snap: Snapshot) -> str:
    """This process's time; a resumed study's time since its first trial beside it."""
    text = _duration(snap.elapsed_s)
    if snap.study_elapsed_s is not None:
        text += f" (study {_duration(snap.study_elapsed_s)}, resumed)"
    return text


def _num(value: float | None, fmt: str = ".4g") -> str:
    return "-" if value is None else format(value, fmt)


def render(snap: Snapshot) -> str:
    """The whole screen as text."""
    stopped = f"   STOPPED: {snap.stopped_by}" if snap.stopped_by else ""
    lines = [f"simreal run: {snap.study}   elapsed {_elapsed(snap)}   "
             f"remaining ≈ {_duration(snap.remaining_s)}{stopped}"]
    lines.append("trials      " + "".join(f"{s:>12}" for s in STATES) + f"{'falls':>8}")
    for fidelity in ("sim", "real"):
        per = snap.counts.get(fidelity, {})
        lines.append(f"  {fidelity:<10}" + "".join(f"{per.get(s, 0):>12}" for s in STATES)
                     + f"{snap.falls.get(fidelity, 0):>8}")
    lines.append(f"iterations  {snap.told} of ≤ {snap.max_iterations}   ΔH {_num(snap.last_delta_h)}   "
                 f"filtered {_num(snap.filtered)} (stop below {_num(snap.threshold)})")
    if snap.recommendation:
        rec = snap.recommendation
        params = ", ".join(f"{k}={v:.4g}" for k, v in rec["params"].items())
        lines.append(f"best        {params}   "
                     f"predicted J_real {rec['predicted_cost']:.4g} ± {rec['predicted_std']:.2g}")
    else:
        lines.append("best        - (no result yet)")
    lines.append(f"workers     {len(snap.workers)} alive")
    for w in snap.workers:
        doing = f"trial {w['current']}" if w.get("current") else "idle"
        if w.get("current") and w.get("progress") is not None:
            doing += f" {100 * w['progress']:.0f}%"
        lines.append(f"  {w['fidelity']:<5} {w['name']:<28} {doing}")
    if snap.robot_waiting:
        lines.append(f"robot       waiting: {snap.robot_waiting}")
    return "\n".join(lines)


def one_line(snap: Snapshot) -> str:
    sim, real = snap.counts.get("sim", {}), snap.counts.get("real", {})
    rec = snap.recommendation
    best = "" if not rec else " best " + ",".join(f"{v:.3g}" for v in rec["params"].values()) + \
        f" J≈{rec['predicted_cost']:.4g}"
    # an interrupted real trial holds the robot until an operator decides: the one line must say so
    operator = f" real interrupted {real['interrupted']}: {snap.robot_waiting or ''}" if real.get("interrupted") \
        else ""
    return (f"[{_elapsed(snap)}] it {snap.told} sim {sim.get('done', 0)}+{sim.get('running', 0)} "
            f"real {real.get('done', 0)}+{real.get('running', 0)} falls {snap.falls.get('sim', 0)}/"
            f"{snap.falls.get('real', 0)} ΔH~{_num(snap.filtered, '.3g')}{best}{operator}"
            + (f" stopped: {snap.stopped_by}" if snap.stopped_by else ""))


class Display:
    """Redraws at most every `interval` seconds (always for the final snapshot). A stream that can no longer
    be written (its pipe's reader exited, its terminal hung up) ends the display, not the study: the run's
    state is in its ledger and logs."""

    NOTES = 5  # the operator's last lines kept below a terminal's screen

    def __init__(self, stream: TextIO = sys.stdout, interval: float = 1.0) -> None:
        self.stream: TextIO | None = stream
        self.interval = interval
        self.tty = stream.isatty()
        self._last = 0.0
        self._last_line = ""
        self.notes: list[str] = []

    def note(self, text: str) -> bool:
        """Keep a line for the operator (a child of the run started again) below a terminal's screen, from the
        next redraw on: printed between two redraws it would be wiped by the next within a second. False where
        there is no screen (one line per update: the caller prints it, in order with them) or it stopped."""
        if not self.tty or self.stream is None:
            return False
        self.notes = (self.notes + [text])[-self.NOTES:]
        self._last = 0.0  # redraw at the next update
        return True

    def __call__(self, snap: Snapshot) -> None:
        now = time.monotonic()
        if self.stream is None or (snap.stopped_by is None and now - self._last < self.interval):
            return
        self._last = now
        if self.tty:
            text = "\x1b[H\x1b[J" + render(snap) + "\n" + "".join(f"{note}\n" for note in self.notes)
        else:
            line = one_line(snap)
            if line == self._last_line:
                return
            self._last_line, text = line, line + "\n"
        try:
            self.stream.write(text)
            self.stream.flush()
        except OSError as exc:  # BrokenPipeError, EIO: nobody reads it any more
            log.warning("the progress display stopped: its output cannot be written (%s); the run goes on", exc)
            self.stream = None
