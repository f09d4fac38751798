"""What a run returns: one record per target, how it is shown, and the Ctrl-C exception.

A record is a dict ``{target, key, status, why, path, seconds[, record, log_tail,
exit_status, shared_with, host, refused]}`` (``refused``: a failed target that was not
run because a symlink is among its files); ``status`` is one of :data:`STATUSES`. The
local pool (:mod:`cases.runner.pool`) and the dask executor
(:mod:`cases.runner.distributed`) both report records with :func:`report` and
raise :class:`Interrupted` on Ctrl-C.
"""

from __future__ import annotations

STATUSES = ("skipped", "done", "failed", "locked", "interrupted")


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during run_targets; ``records`` holds what finished (and what was stopped)."""

    def __init__(self, records):
        super().__init__("interrupted")
        self.records = records


def report(progress, rec: dict) -> None:
    """Close the progress line of ``rec``'s target with its outcome."""
    s = rec["status"]
    if s == "done":
        progress.finish(rec["target"], "done", f"{rec['seconds']:.1f} s → {rec['path']}")
    elif s == "skipped":
        progress.finish(rec["target"], "skipped", "")
    elif s == "failed" and rec.get("refused"):  # nothing ran, no failure record (a symlink among its files)
        progress.finish(rec["target"], "failed", rec["why"])
    elif s == "failed":
        progress.finish(rec["target"], "failed", f"{rec['why']} (record: {rec.get('record', '—')})")
    else:
        progress.finish(rec["target"], s, rec["why"])


def not_started(target, why: str = "not started (interrupted)") -> dict:
    """The record of a target that never ran because the run was interrupted."""
    return {"target": target.name, "status": "interrupted", "why": why, "path": "", "seconds": 0.0}
