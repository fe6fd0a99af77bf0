"""Output options are checked before any work: one line, exit 2; missing folders are made at write time."""

from __future__ import annotations

import pytest

from grammargrasp.commands.outputs import check_output
from grammargrasp.errors import InputError
from grammargrasp.output import write_text


def test_a_file_in_the_way_a_folder_for_a_file_and_a_bad_picture_suffix_are_refused(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="is a file, not a folder"):
        check_output(tmp_path / "f" / "out.json", "json")
    with pytest.raises(InputError, match="is a folder"):
        check_output(tmp_path, "json")
    with pytest.raises(InputError, match=r"must end in \.png or \.gif"):
        check_output(tmp_path / "x.bmp", "render")
    check_output(tmp_path / "new" / "deeper" / "x.png", "plot")  # missing folders are fine: made on write


def test_writes_make_missing_folders(tmp_path):
    p = write_text(tmp_path / "a" / "b" / "c.json", "{}\n")
    assert p.read_text() == "{}\n"


@pytest.mark.parametrize("args, message", [
    (["explore", "--target", "box:0.05", "--render", "best.bmp"], "must end in .png or .gif"),
    (["data", "targets", "--out", "FILE/t.h5"], "is a file, not a folder"),
    (["data", "targets", "--count", "2", "--out", "DIR", "--overwrite"], "is a folder"),  # issue 11.2
    (["grasp", "--target", "box:0.05", "--pose", "0,0,0,0,1,0,0", "--json", "DIR"], "is a folder"),
    (["evaluate", "ae1", "--checkpoint", "w", "--data", "t.h5", "--plot", "FILE/p.png"], "is a file, not a folder"),
])
def test_cli_refuses_bad_outputs_before_any_work(args, message, tmp_path):
    from conftest import run_cli

    (tmp_path / "FILE").write_text("x")
    (tmp_path / "DIR").mkdir()
    proc = run_cli(*args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["DIR", "FILE"]  # nothing written
