"""``granbench show-result``: what a result file claims and whether its data can be used.

Before (the issue-24 re-probe): a file that export, load and report refuse (HDF5 external storage,
no checksums) was shown with exit 0 and "completed True" and nothing else, as if it were good.
Now the attributes come first (a damaged file still shows what it claims) and a ``data`` line gives
the verdict of the same checks the readers make (cases.results.verify_result); exit 2 when refused.
"""

from __future__ import annotations

from granbench.cli.main import main
from tests.unit.test_bad_inputs_trust import _external, crafted


def test_a_good_result_is_described_with_its_environment(tmp_path, capsys):
    p = crafted(None)(tmp_path / "res", tmp_path)
    assert main(["show-result", str(p)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{p}\n") and "  completed              True" in out
    assert "  data                   readable (structure checked, checksums match)" in out
    assert "  this environment" in out


def test_a_file_the_readers_refuse_says_so_and_exits_2(tmp_path, capsys):
    (tmp_path / "res").mkdir()
    ext = crafted(_external)(tmp_path / "res", tmp_path)
    assert main(["show-result", str(ext)]) == 2
    out = capsys.readouterr().out
    assert "  completed              True" in out                 # what it claims …
    assert "  data                   NOT USABLE: refused:" in out and "external storage" in out   # … and the verdict
    assert "export, load and report refuse it" in out
    old = crafted(None, checksum=False)(tmp_path / "old", tmp_path)
    assert main(["show-result", str(old)]) == 2
    assert "NOT USABLE: written without checksums" in capsys.readouterr().out
