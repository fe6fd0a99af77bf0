"""A smoke test of every command and subcommand the parser registers: ``--help`` prints its usage and
exits 0, and one bad input exits 2 with one line on stderr naming the problem. In-process through
``grammargrasp.cli.main`` (a fresh interpreter per command would take minutes: building the parser
imports every stage), plus the real entry point once."""

from __future__ import annotations

import argparse

import pytest
from conftest import run_cli

from grammargrasp.cli import build_parser, main


def commands(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    """Every command path under ``parser``: ("data",), ("data", "targets"), ..., found from its subparsers."""
    found = [path] if path else []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                found += commands(sub, (*path, name))
    return found


COMMANDS = [" ".join(p) for p in commands(build_parser())]

BAD_INPUT = {
    "data": (["data", "nosuch"], "invalid choice: 'nosuch'"),
    "data targets": (["data", "targets", "--count", "0", "--out", "t.h5"], "--count must be positive"),
    "data import-mesh": (["data", "import-mesh", "nosuch.stl", "--units", "mm", "--out", "m.h5"],
                         "nosuch.stl does not exist"),
    "data fingertips": (["data", "fingertips", "--count", "0", "--out", "f.h5"], "--count must be positive"),
    "data grasps": (["data", "grasps", "--targets", "nosuch.h5", "--fingertips", "nosuch.h5", "--out", "g.h5"],
                    "nosuch.h5 does not exist"),
    "show": (["show", "nosuch.h5", "--out", "s.png"], "nosuch.h5 does not exist"),
    "grasp": (["grasp", "--target", "box:0", "--pose", "0,0,0,0,1,0,0"], "box edges must be positive"),
    "train": (["train", "ae1", "--data", "nosuch.h5", "--out", "r1"], "dataset nosuch.h5 does not exist"),
    "evaluate": (["evaluate", "ae1", "--checkpoint", "nosuch", "--data", "nosuch.h5"], "sidecar not found"),
    "explore": (["explore", "--target", "nosuch.stl", "--units", "mm", "--space", "pose", "--out", "e"],
                "nosuch.stl does not exist"),
    "design": (["design", "--target", "nosuch.stl", "--units", "mm", "--budget", "0"], "--budget: must be a positive"),
    "design-compare": (["design-compare", "--out", "dc"], "needs --targets and --fingertips"),
    "adapt": (["adapt", "--targets", "t.h5", "--fingertips", "f.h5", "--threshold", "1.5", "--out", "a"],
              "--threshold"),
    "reproduce": (["reproduce", "--out", "afile/r"], "is a file, not a folder"),
    "sweep": (["sweep", "--targets", "nosuch.h5", "--out", "sw"], "nosuch.h5 does not exist"),
    "bench": (["bench", "nosuch"], "invalid choice: 'nosuch'"),
    "bench data": (["bench", "data", "--count", "0", "--out", "b.json"], "count must be positive"),
    "bench sim": (["bench", "sim", "--episodes", "0", "--out", "b.json"], "--episodes must be at least 2"),
    "bench train": (["bench", "train", "--steps", "0", "--out", "b.json"], "--steps: must be a positive integer"),
    "bench explore": (["bench", "explore", "--budget", "0", "--out", "b.json"], "--budget must be positive"),
    "bench physics": (["bench", "physics", "--out", "afile/b.json"], "is a file, not a folder"),
    "bench penalty": (["bench", "penalty", "--targets", "nosuch.h5", "--fingertips", "nosuch.h5", "--out",
                       "b.json"], "nosuch.h5 does not exist"),
    "bench basis": (["bench", "basis", "--targets", "nosuch.h5", "--fingertips", "nosuch.h5", "--out", "b.json"],
                    "nosuch.h5 does not exist"),
    "bench experiments": (["bench", "experiments", "--pairs", "0", "--out", "b.json"], "must be positive"),
    "bench design": (["bench", "design", "--targets", "t.h5", "--fingertips", "f.h5", "--parts", "0"],
                     "--parts: must be a positive integer"),
    "bench scenes": (["bench", "scenes", "--targets", "t.h5", "--fingertips", "f.h5", "--pads", "0"],
                     "--pads: must be a positive integer"),
    "demo": (["demo", "--out", "afile/d"], "is a file, not a folder"),
}
"""One bad input per command (argv, a piece of the expected message); every registered command needs one."""


def exit_code(argv: list[str]) -> int:
    """``grammargrasp ARGV`` in this process: the exit code, whether main returns it or argparse exits."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def test_every_registered_command_has_a_bad_input_case():
    assert len(COMMANDS) > 10 and "data targets" in COMMANDS and "bench sim" in COMMANDS
    assert sorted(BAD_INPUT) == sorted(COMMANDS)


@pytest.mark.parametrize("command", ["", *COMMANDS], ids=["grammargrasp", *COMMANDS])
def test_help_prints_the_usage_and_exits_0(command, capsys):
    assert exit_code([*command.split(), "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: grammargrasp {command}".rstrip())
    assert "options:" in out


@pytest.mark.parametrize("command", COMMANDS)
def test_a_bad_input_is_one_line_and_exit_2(command, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("a file where a folder is needed")
    argv, needle = BAD_INPUT[command]
    assert exit_code(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"grammargrasp {argv[0]}") and "error:" in lines[0], captured.err
    assert needle in lines[0]
    assert captured.out == ""


def test_the_entry_point_itself_lists_every_command_and_fails_in_one_line(tmp_path):
    top = run_cli("--help", cwd=tmp_path)
    assert top.returncode == 0 and top.stdout.startswith("usage: grammargrasp")
    assert all(c.split()[0] in top.stdout for c in COMMANDS)
    bad = run_cli(*BAD_INPUT["grasp"][0], cwd=tmp_path)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert bad.stderr.strip() == "grammargrasp grasp: error: box edges must be positive, got [0.0, 0.0, 0.0]"


@pytest.mark.parametrize("bench", ["experiments", "explore", "penalty", "basis"])
def test_a_bench_records_the_weights_it_ran_with_as_a_flag_its_parser_takes(bench: str) -> None:
    """The benches that load AE3 weights write their command with ``--weights``, the default by name, so the
    command in their JSON reruns with the same weights after the default changes."""
    from grammargrasp import weights
    from grammargrasp.commands.bench import weights_flag

    assert weights_flag(None) == f" --weights {weights.DEFAULT}" and weights_flag("masked") == " --weights masked"
    argv = ["bench", bench, "--targets", "t.h5", "--fingertips", "f.h5"] if bench in ("penalty", "basis") else \
        ["bench", bench]
    args = build_parser().parse_args([*argv, *weights_flag(None).split()])
    assert args.weights == weights.DEFAULT
