"""The public API: ``import grammargrasp`` is light, every exported name resolves, and docs/api.md runs
as written, printing the outputs it shows."""

from __future__ import annotations

import contextlib
import io
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "api.md"
BLOCK = re.compile(r"```python\n(.*?)```\n(?:\n```text\n(.*?)```\n)?", re.S)


def page_blocks() -> list[tuple[str, str | None]]:
    """(code, expected output or None) of each python block of docs/api.md, in order."""
    return [(m.group(1), m.group(2)) for m in BLOCK.finditer(PAGE.read_text())]


def test_import_is_light_and_every_exported_name_resolves():
    code = ("import sys, grammargrasp as gg; heavy = [m for m in ('torch', 'mujoco', 'h5py', 'gymnasium') "
            "if m in sys.modules]; print(heavy); print(sorted(gg.__all__) == sorted(gg._EXPORTS))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["[]", "True"]
    import grammargrasp as gg

    for name in gg.__all__:
        assert getattr(gg, name).__name__ == name
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        gg.nope  # noqa: B018


def test_the_adaptation_settings_are_validated_naming_field_and_flag():
    import grammargrasp as gg

    with pytest.raises(gg.InputError, match=r"pairs_per_kind \(--pairs\) must be a positive integer"):
        gg.AdaptExperiment(pairs_per_kind=0)
    with pytest.raises(gg.InputError, match=r"--changes"):
        gg.AdaptExperiment(kinds=("both",))
    with pytest.raises(gg.InputError, match=r"--threshold"):
        gg.AdaptExperiment(threshold=0)


def test_grasp_renders_the_grasp_it_scores_and_refuses_a_bad_pose(tmp_path):
    import grammargrasp as gg

    t = gg.generate_targets(tmp_path / "t.h5", gg.TargetConfig(parts=2, samples=2, edge_range=(0.04, 0.055)),
                            seed=1, progress=False)
    sample = gg.read_target(t, 1)
    pose = gg.start_pose(sample)
    plain = gg.grasp(f"{t}:1", "flat", pose)  # a dataset reference and a family name work as on the CLI
    drawn = gg.grasp(sample, gg.default_fingertip("flat"), pose, render=tmp_path / "g.png")
    assert drawn == plain  # rendering records the episode, it does not change it
    assert (tmp_path / "g.png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(gg.InputError, match=r"shape \(N, 7\)"):
        gg.grasp(sample, "flat", pose[:6])


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    """The page's blocks run in order in one namespace and one fresh folder, each once, on demand. Torch on
    one thread: the two cores here are shared, and the outputs must not depend on the thread count."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield {"blocks": page_blocks(), "namespace": {"__name__": "api_page"}, "printed": [],
           "dir": tmp_path_factory.mktemp("api-page")}
    torch.set_num_threads(threads)


def test_every_python_block_of_the_api_page_shows_its_output():
    blocks = page_blocks()
    assert len(blocks) >= 6 and all(expected is not None for _, expected in blocks)


@pytest.mark.parametrize("k", range(1, len(page_blocks()) + 1))
def test_the_api_page_runs_as_written_and_prints_what_it_shows(page, k, monkeypatch):
    monkeypatch.chdir(page["dir"])
    while len(page["printed"]) < k:  # run the blocks before this one first (once, in order)
        i = len(page["printed"])
        code = page["blocks"][i][0]
        printed = io.StringIO()
        page["printed"].append(None)  # a block that raised is not run again: later blocks fail on its state
        with contextlib.redirect_stdout(printed):
            exec(compile(code, f"docs/api.md block {i + 1}", "exec"), page["namespace"])
        page["printed"][i] = printed.getvalue()
    got, expected = page["printed"][k - 1], page["blocks"][k - 1][1]
    assert got == expected, f"block {k} of docs/api.md printed:\n{got}"
