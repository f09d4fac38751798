"""The command line describes itself: --version, and the shared options' help (issue 13 item 9)."""

from __future__ import annotations

import re

import pytest

from granbench.cli.main import main


def test_version_names_the_package_commit_and_solver_sources(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert re.match(r"granbench \d+\.\d+\.\d+ \(commit \S+; dem source [0-9a-f]{12}, mpm source [0-9a-f]{12}; "
                    r"Python 3\.\d+", out), out


@pytest.mark.parametrize("cmd", [["run"], ["status"], ["clean"], ["report"], ["sweep"]])
def test_shared_options_have_help_with_an_example(cmd, capsys):
    with pytest.raises(SystemExit):
        main([*cmd, "--help"])
    out = " ".join(capsys.readouterr().out.split())     # argparse wraps lines
    assert "--set geometry.inclination_deg=35" in out, out
    assert "dem, mpm or both" in out
    assert "$GRANBENCH_RESULTS if set, else results/ in the repository" in out
