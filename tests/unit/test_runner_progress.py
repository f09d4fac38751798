"""Progress display: parsing worker lines, plain lines off a terminal, a redrawn block on one, quiet mode."""

import io
import re

from granbench.cases.runner.progress import Progress, bar, describe, parse_progress

STAMP = r"\d\d:\d\d:\d\d"

LINE = "progress sim_t=0.75 end_t=1.5 steps=375 steps_per_s=1234.5 eta_s=65"


def test_parse_and_describe():
    p = parse_progress(LINE)
    assert p == {"sim_t": 0.75, "end_t": 1.5, "steps": 375, "steps_per_s": 1234.5, "eta_s": 65}
    assert describe(p) == "run: t = 0.750 / 1.500 s ( 50 %), 1,234 steps/s, ETA 1:05"
    assert parse_progress("wrote x.h5") is None and parse_progress("progress garbage") is None
    assert bar(1, 4, width=8) == "[##......] 1/4 done"


def test_the_settling_phase_is_named_and_its_eta_is_a_bound():
    p = parse_progress("progress phase=preparation sim_t=0.2 end_t=2 steps=100 steps_per_s=500 eta_s=30")
    assert describe(p) == "settling: t = 0.200 s of at most 2.000 s (ends when at rest), 500 steps/s, ETA ≤ 0:30"


def test_the_bar_moves_with_a_running_target():
    """One target at 88 % of its run: the bar is not left at 0/1."""
    out = io.StringIO()
    pr = Progress(1, stream=out, interval_s=0)
    pr.start("a / dem")
    pr.update("a / dem", "progress phase=run sim_t=0.88 end_t=1 steps=10 steps_per_s=5 eta_s=2")
    line = [ln for ln in out.getvalue().splitlines() if "a / dem: run:" in ln][-1]
    assert "[#####################...] 0/1 done, 88 % of the work" in line
    assert bar(0, 1, width=10, running=0.88) == "[#########.] 0/1 done, 88 % of the work"


def test_plain_lines_off_a_terminal():
    out = io.StringIO()
    pr = Progress(2, stream=out, interval_s=3600)
    pr.start("a / dem", "missing (no result yet)")
    pr.update("a / dem", LINE)
    pr.update("a / dem", LINE)                                 # rate-limited: not printed again
    pr.update("a / dem", "progress sim_t=1.5 end_t=1.5 steps=750 steps_per_s=1000 eta_s=0")  # the end always is
    pr.finish("a / dem", "done", "1.0 s")
    pr.finish("b / mpm", "failed", "worker crashed")
    pr.close()
    text = out.getvalue()
    assert "\r" not in text and "\x1b[" not in text
    lines = text.splitlines()
    assert lines[0] == "run  a / dem: missing (no result yet)"
    assert sum("a / dem: run: t = " in ln for ln in lines) == 2
    assert all(re.match(STAMP, ln) for ln in lines if "a / dem: run:" in ln), "plain progress lines carry the time"
    assert any(re.fullmatch(STAMP + r" done a / dem: 1.0 s   \[############............\] 1/2 done", ln)
               for ln in lines), lines
    assert "FAIL b / mpm: worker crashed" in text
    assert lines[-1].startswith("2 target(s): 1 done, 1 failed in ")


def test_terminal_block_is_redrawn_in_place():
    out = io.StringIO()
    pr = Progress(1, stream=out, tty=True)
    pr.start("a / dem")
    pr._last_draw = 0
    pr.update("a / dem", LINE)
    assert "\x1b[" in out.getvalue() and "a / dem: run: t = 0.750" in out.getvalue()
    pr.finish("a / dem", "done")
    pr.close()
    assert "1 target(s): 1 done in " in out.getvalue().splitlines()[-1]


def test_quiet_prints_failures_and_the_summary_only():
    out = io.StringIO()
    pr = Progress(2, stream=out, quiet=True)
    pr.log("skip x")
    pr.start("a / dem")
    pr.update("a / dem", LINE)
    pr.finish("a / dem", "done")
    pr.finish("b / dem", "failed", "boom")
    pr.close()
    lines = out.getvalue().splitlines()
    assert re.match(STAMP + " FAIL b / dem: boom", lines[0]) and lines[1].startswith("2 target(s): 1 done, 1 failed")
    assert len(lines) == 2


def test_the_end_line_is_printed_once_off_a_terminal():
    """The driver reports the end twice (the loop's last report and the whole-loop rate): the
    100 % line comes out once, whatever the rate limit (issue 30 item 3)."""
    end = "progress phase=run sim_t=1.5 end_t=1.5 steps=750 steps_per_s=1000 eta_s=0"
    for interval in (0, 3600):
        out = io.StringIO()
        pr = Progress(1, stream=out, interval_s=interval)
        pr.start("a / dem")
        pr.update("a / dem", LINE)
        pr.update("a / dem", end)
        pr.update("a / dem", end.replace("steps_per_s=1000", "steps_per_s=990"))
        pr.finish("a / dem", "done")
        pr.close()
        text = out.getvalue()
        assert text.count("(100 %)") == 1, text
