"""Progress display of the runner: one live line per running target and an overall bar.

No dependency (tqdm is not installed in the project's environment and ``rich``
is not a declared dependency): on a terminal the block of live lines is
redrawn in place with ANSI cursor movement; elsewhere (CI, a log file, a pipe)
progress comes out as plain, rate-limited lines without carriage returns, each
starting with the wall-clock time (HH:MM:SS), the end of each phase once;
``quiet`` prints only failures and the final summary.

Workers report ``progress sim_t=… end_t=… steps=… steps_per_s=… eta_s=…``
(:mod:`cases.runner.worker`); :func:`parse_progress` reads such a line.
"""

from __future__ import annotations

import io
import os
import re
import sys
import threading
import time

_PROGRESS = re.compile(r"^progress\s+(.*)$")


def parse_progress(line: str) -> dict | None:
    """``progress sim_t=0.1 end_t=1 steps=5 steps_per_s=9 eta_s=3`` → dict of floats (None if not one)."""
    m = _PROGRESS.match(line.strip())
    if not m:
        return None
    out = {}
    for item in m.group(1).split():
        k, _, v = item.partition("=")
        if k == "phase":  # "preparation" (settling) or "run"
            out[k] = v
            continue
        try:
            out[k] = float(v)
        except ValueError:
            return None
    return out if "sim_t" in out and "end_t" in out else None


def _fmt_eta(s: float | None) -> str:
    if s is None or s != s or s == float("inf"):
        return "?"
    s = int(round(s))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


def describe(p: dict) -> str:
    """One-line text of a parsed progress record, naming its phase. The run phase counts to the
    case's end time; the preparation (DEM settling, MPM damped settling) ends when the sample is
    at rest, so its end time is an upper bound and so is its ETA ("ETA ≤ …"). Each phase's ETA
    is measured over that phase alone (cases.runner.worker)."""
    frac = p["sim_t"] / p["end_t"] if p["end_t"] else 0.0
    rate = f"{p.get('steps_per_s', 0):,.0f} steps/s"
    if p.get("phase") == "preparation":
        return (f"settling: t = {p['sim_t']:.3f} s of at most {p['end_t']:.3f} s (ends when at rest), {rate}, "
                f"ETA ≤ {_fmt_eta(p.get('eta_s'))}")
    return (f"run: t = {p['sim_t']:.3f} / {p['end_t']:.3f} s ({100 * frac:3.0f} %), {rate}, "
            f"ETA {_fmt_eta(p.get('eta_s'))}")


def run_fraction(p: dict) -> float:
    """How far a target is, 0–1: the run phase's simulated fraction (the preparation counts 0)."""
    if p.get("phase") == "preparation" or not p["end_t"]:
        return 0.0
    return min(max(p["sim_t"] / p["end_t"], 0.0), 1.0)


def bar(done: int, total: int, width: int = 24, running: float = 0.0) -> str:
    """``[####....] done/total``; the fill also counts ``running``, the summed fractions (0–1 each)
    of the targets still running, so a single long target moves the bar as it goes."""
    frac = min((done + running) / total, 1.0) if total else 1.0
    full = int(round(width * frac))
    tail = f", {100 * frac:.0f} % of the work" if running > 0 else ""
    return "[" + "#" * full + "." * (width - full) + f"] {done}/{total} done{tail}"


def stamp() -> str:
    """Local wall-clock time for plain (non-terminal) lines, HH:MM:SS."""
    return time.strftime("%H:%M:%S")


class Progress:
    """Thread-safe progress reporter.

    ``start(name, why)`` a target begins, ``update(name, line)`` a worker output
    line (progress lines are parsed, others ignored here), ``finish(name, status, msg)``
    a target ends (done / skipped / failed / locked / interrupted), ``log(msg)``
    an arbitrary message, ``close()`` the end (prints the summary).
    """

    def __init__(self, total: int, *, stream=None, quiet: bool = False, tty: bool | None = None,
                 interval_s: float | None = None):
        self.stream = stream or sys.stdout
        self.total = total
        self.quiet = quiet
        self.tty = (hasattr(self.stream, "isatty") and self.stream.isatty()) if tty is None else tty
        if os.environ.get("TERM") == "dumb":
            self.tty = False
        self.interval_s = (float(os.environ.get("GRANBENCH_PROGRESS_INTERVAL_S", 10)) if interval_s is None
                           else interval_s)
        self._lock = threading.Lock()
        self._live: dict[str, str] = {}       # name → last progress text
        self._frac: dict[str, float] = {}     # name → run fraction of a running target
        self._last_plain: dict[str, float] = {}
        self._ended: set = set()              # (name, phase) whose end line was printed (plain lines)
        self._drawn = 0
        self._last_draw = 0.0
        self.counts: dict[str, int] = {}
        self.t0 = time.time()

    # -- terminal block
    def _clear(self):
        if self.tty and self._drawn:
            self.stream.write(f"\x1b[{self._drawn}F\x1b[J")
            self._drawn = 0

    def _draw(self):
        if not self.tty or self.quiet:
            return
        lines = [f"  {n}: {txt}" for n, txt in self._live.items()]
        lines.append(f"{self._bar()}  running {len(self._live)}, elapsed {_fmt_eta(time.time() - self.t0)}")
        cols = 200
        try:
            cols = os.get_terminal_size(self.stream.fileno()).columns or 200
        except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
            pass
        cols = cols if cols >= 20 else 200
        self.stream.write("".join(line[: cols - 1] + "\n" for line in lines))
        self.stream.flush()
        self._drawn = len(lines)
        self._last_draw = time.time()

    def _bar(self) -> str:
        return bar(sum(self.counts.values()), self.total, running=sum(self._frac.values()))

    def _emit(self, msg: str):
        self._clear()
        self.stream.write(msg + "\n")
        self._draw()
        self.stream.flush()

    # -- events
    def log(self, msg: str, *, important: bool = False):
        if self.quiet and not important:
            return
        with self._lock:
            self._emit(msg)

    def start(self, name: str, why: str = ""):
        with self._lock:
            self._live[name] = "starting"
            self._ended = {k for k in self._ended if k[0] != name}
            if not self.quiet:
                self._emit(f"run  {name}: {why}" if why else f"run  {name}")

    def update(self, name: str, line: str):
        p = parse_progress(line)
        if p is None:
            return
        text = describe(p)
        with self._lock:
            self._live[name] = text
            self._frac[name] = run_fraction(p)
            if self.quiet:
                return
            now = time.time()
            if self.tty:
                if now - self._last_draw >= 0.1:
                    self._clear()
                    self._draw()
            else:
                at_end = p["sim_t"] >= p["end_t"]
                end_key = (name, p.get("phase", "run"))
                if end_key in self._ended:   # the driver reports the end twice: the line comes out once
                    return
                if at_end or now - self._last_plain.get(name, 0.0) >= self.interval_s:
                    self._last_plain[name] = now
                    if at_end:
                        self._ended.add(end_key)
                    self.stream.write(f"{stamp()}  {name}: {text}   {self._bar()}\n")
                    self.stream.flush()

    def finish(self, name: str, status: str, msg: str = ""):
        with self._lock:
            self._live.pop(name, None)
            self._frac.pop(name, None)
            self.counts[status] = self.counts.get(status, 0) + 1
            important = status in ("failed", "locked", "interrupted")
            if (self.quiet and not important) or status == "skipped":
                return  # skips are announced up front by the runner
            word = {"done": "done", "skipped": "skip", "failed": "FAIL", "locked": "busy",
                    "interrupted": "stop"}.get(status, status)
            line = f"{word} {name}" + (f": {msg}" if msg else "")
            if not self.tty and status != "skipped":
                line = f"{stamp()} {line}   {self._bar()}"
            self._emit(line)

    def close(self) -> str:
        with self._lock:
            self._clear()
            parts = [f"{v} {k}" for k, v in sorted(self.counts.items())]
            summary = (f"{self.total} target(s): " + (", ".join(parts) if parts else "nothing to do")
                       + f" in {time.time() - self.t0:.1f} s")
            self.stream.write(summary + "\n")
            self.stream.flush()
            return summary
