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
    assert "dem, mpm, or both (= all: every registered solver)" in out
    assert "$GRANBENCH_RESULTS if set, else results/ in the repository" in out


# ---- every subcommand answers --help (issue 30 item 1) ----
def _subcommands(parser) -> dict:
    """{name: parser} of the subcommands an argparse parser dispatches to (empty if none)."""
    import argparse
    return {name: p for act in parser._actions if isinstance(act, argparse._SubParsersAction)
            for name, p in act.choices.items()}


def _command_paths():
    """Every command path of ``granbench``, enumerated from the parsers themselves: each top-level
    subcommand and, below it, the subcommands of the parser that really parses it (a command with
    its own parser, granbench/cli/<command>.py, is asked through main.command_parser), so a new
    command or sub-subcommand is covered without editing this list."""
    from granbench.cli.main import build_parser, command_parser
    paths = []

    def walk(path, parser):
        paths.append(path)
        for name, sub in _subcommands(parser).items():
            walk((*path, name), sub)

    top = _subcommands(build_parser())
    assert {"run", "clean", "bench", "report", "baseline"} <= set(top)
    for name in top:
        walk((name,), command_parser(name))
    return paths


COMMAND_PATHS = _command_paths()


def test_the_walk_reaches_nested_subcommands():
    assert ("baseline", "check") in COMMAND_PATHS and ("bench", "dem-bed") in COMMAND_PATHS


def _help(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    out, err = capsys.readouterr()
    return e.value.code, out, err


@pytest.mark.parametrize("flag", ["--help", "-h"])
@pytest.mark.parametrize("path", [(), *COMMAND_PATHS], ids=lambda p: " ".join(p) or "granbench")
def test_every_subcommand_has_help(path, flag, capsys):
    code, out, err = _help([*path, flag], capsys)
    assert code in (0, None), (path, code, err)
    assert out.lstrip().startswith("usage:") and len(out) > 40, out
    assert "Traceback" not in err and "error:" not in err, err


def test_clean_help_does_not_say_to_run(capsys):
    for path in [p for p in COMMAND_PATHS if p[0] == "clean"]:
        _, out, _ = _help([*path, "--help"], capsys)
        text = " ".join(out.split())
        assert "to run" not in text, text
        assert "remove" in text
