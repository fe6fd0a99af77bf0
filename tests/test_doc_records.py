"""The committed records of docs/adapt-shipped.md regenerate its tables exactly (no simulation)."""

from __future__ import annotations

import collections
import hashlib
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("folder", ["adapt-paper", "adapt-paper-m10"])
def test_the_docs_tables_come_from_the_committed_records(folder):
    from grammargrasp.explore import summarize
    from grammargrasp.explore.adapt import read_records
    from grammargrasp.report import adaptation_table

    records = read_records(ROOT / "docs" / "data" / folder / "records.jsonl")
    assert len(records) == 600  # 20 pairs of each change x 5 seeds x 3 agents
    table = adaptation_table(summarize(records))
    assert table in (ROOT / "docs" / "adapt-shipped.md").read_text()


def test_the_grasp_aware_tables_come_from_the_committed_records():
    """docs/grasp-aware.md: the grasp-aware agents' records merged with the baselines' (which do not
    depend on the weights) regenerate its adaptation table exactly."""
    from grammargrasp.commands.adapt import merge_runs
    from grammargrasp.explore import summarize
    from grammargrasp.report import adaptation_table

    data = ROOT / "docs" / "data"
    records, settings = merge_runs([data / "adapt-grasp-aware" / "records.jsonl",
                                    data / "adapt-baselines" / "records.jsonl"])
    assert len(records) == 320  # 20 pairs of each change x 2 seeds x 4 agents
    assert sorted(settings["agents"]) == ["latent", "pose", "pose-learned-start", "pose-reanchored"]
    table = adaptation_table(summarize(records))
    assert table in (ROOT / "docs" / "grasp-aware.md").read_text()


def test_the_second_grasp_aware_tables_come_from_the_committed_records():
    """docs/grasp-aware.md, second version (proposal start, first-batch screen): its records merged with
    the baselines' regenerate its adaptation table exactly."""
    from grammargrasp.commands.adapt import merge_runs
    from grammargrasp.explore import summarize
    from grammargrasp.report import adaptation_table

    data = ROOT / "docs" / "data"
    records, settings = merge_runs([data / "adapt-grasp-aware-v2" / "records.jsonl",
                                    data / "adapt-baselines" / "records.jsonl"])
    assert len(records) == 400  # 20 pairs of each change x 2 seeds x 5 agents
    assert sorted(settings["agents"]) == ["latent", "latent-no-screen", "pose", "pose-learned-start",
                                          "pose-reanchored"]
    table = adaptation_table(summarize(records))
    assert table in (ROOT / "docs" / "grasp-aware.md").read_text()


def test_the_third_grasp_aware_tables_come_from_the_committed_records():
    """docs/grasp-aware.md, third version (latent-transfer): its records merged with the second
    version's and the baselines' regenerate its table exactly, with latent among the baselines."""
    from grammargrasp.commands.adapt import merge_runs
    from grammargrasp.explore import summarize
    from grammargrasp.report import adaptation_table

    data = ROOT / "docs" / "data"
    records, settings = merge_runs([data / "adapt-grasp-aware-v3" / "records.jsonl",
                                    data / "adapt-grasp-aware-v2" / "records.jsonl",
                                    data / "adapt-baselines" / "records.jsonl"])
    assert len(records) == 480  # 20 pairs of each change x 2 seeds x 6 agents
    summary = summarize(records, baselines=("pose", "pose-reanchored", "pose-learned-start", "latent-no-screen",
                                            "latent"))
    assert adaptation_table(summary) in (ROOT / "docs" / "grasp-aware.md").read_text()
    v2 = {(r.pair, r.seed): r.to_dict() for r in records if r.agent == "latent" and r.kind == "target"}
    for r in records:
        if r.agent == "latent-transfer" and r.kind == "target":
            assert {**r.to_dict(), "agent": "latent"} == v2[(r.pair, r.seed)]  # the same code path


def _signed(figure: str) -> str:
    """'29.1% [-16.7%, 54.8%]' (the report's form) -> '+29.1 % [-16.7, +54.8]' (the doc's)."""
    import re

    v, lo, hi = (float(x) for x in re.findall(r"-?\d+\.\d+", figure))
    return f"{v:+.1f} % [{lo:+.1f}, {hi:+.1f}]"


def _assert_sweep_rows(doc: str, rows) -> None:
    """Each (records, space, label) gives the doc's sweep row: runs, reach rate and the two medians."""
    from grammargrasp.sweep import summarize_sweep

    for records, space, label in rows:
        a = summarize_sweep(records)["spaces"][space]["all"]
        row = (f"| {label} | {a['runs']} | {a['reach_rate']:.2f} | {a['median_episodes_to_80']:.0f} | "
               f"{a['median_episodes_capped']:.0f} |")
        assert row in doc, row


def _sweep_records(name: str) -> list[dict]:
    """The records of the committed sweep docs/data/NAME."""
    return [json.loads(x) for x in (ROOT / "docs" / "data" / name / "records.jsonl").read_text().splitlines()]


def _assert_paired_in_doc(doc: str, records: list[dict], comparisons) -> None:
    """Each (other records, other space, (only_a, only_b), text): the run-by-run comparison of the latent search
    of ``records`` with that space of ``other`` reaches (only_a, only_b) runs that the other does not, and its
    mean difference with interval reads as ``text`` (which may add bold), which is in ``doc``."""
    from grammargrasp.sweep import paired

    for other, space, (only_a, only_b), text in comparisons:
        p = paired(records, other, "latent", space)
        lo, hi = p["interval"]
        assert (p["only_a"], p["only_b"]) == (only_a, only_b)
        assert f"{p['mean_difference']:+.1f} episodes [{lo:+.1f}, {hi:+.1f}]" in text and text in doc


def _held_out_table(folders: tuple[str, ...], baselines: tuple[str, ...], runs: int,
                    tags: tuple[str, ...] | None = None) -> tuple[str, str]:
    """(the adapt report's table of the merged held-out records in docs/data/FOLDER, docs/grasp-aware.md);
    ``tags`` as `adapt --report --tag`."""
    from grammargrasp.commands.adapt import merge_runs
    from grammargrasp.explore import summarize
    from grammargrasp.report import adaptation_table

    records, settings = merge_runs([ROOT / "docs" / "data" / f / "records.jsonl" for f in folders],
                                   None if tags is None else list(tags))
    assert len(records) == runs and settings["split"] == "test"
    return (adaptation_table(summarize(records, baselines=baselines)),
            (ROOT / "docs" / "grasp-aware.md").read_text())


@pytest.mark.parametrize("folders, baselines, rows", [
    (["seed0-spread", "seed0-v3", "seed0-reanch"], ("latent", "pose-reanchored"),
     [("1", "latent"), ("1", "pose-reanchored")]),
    (["seed1"], ("latent-transfer", "latent", "pose-reanchored"),
     [("2", "latent-transfer"), ("2", "pose-reanchored")]),
])
def test_the_latent_spread_validation_figures_come_from_the_committed_records(folders, baselines, rows):
    """docs/grasp-aware.md, `latent-spread` on the validation split: each improvement row (phase 2 and
    phase 1, all changes) is the committed records' report figure."""
    from grammargrasp.commands.adapt import merge_runs
    from grammargrasp.explore import summarize
    from grammargrasp.report import adaptation_table

    data = ROOT / "docs" / "data" / "val-latent-spread"
    records, settings = merge_runs([data / f / "records.jsonl" for f in folders])
    assert settings["split"] == "val"
    table = adaptation_table(summarize(records, baselines=baselines))
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    for set_name, baseline in rows:
        line = next(x for x in table.splitlines() if x.startswith(f"| latent-spread vs {baseline} | all |"))
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert f"| {set_name} | `{baseline}` | {_signed(cells[2])} | {_signed(cells[4])} |" in doc


@pytest.mark.parametrize("folders, set_name, candidates", [
    (["val-knn-prior/seed0", "val-latent-spread/seed0-spread", "val-latent-spread/seed0-v3",
      "val-latent-spread/seed0-reanch"], "1", ("latent", "pose-reanchored")),
    (["val-knn-prior/seed1", "val-latent-spread/seed1"], "2", ("latent-transfer", "pose-reanchored")),
])
def test_the_knn_prior_validation_figures_come_from_the_committed_records(folders, set_name, candidates):
    """docs/grasp-aware.md, `pose-knn-prior` on the validation split: each row against it is the committed
    records' report figure."""
    from grammargrasp.commands.adapt import merge_runs
    from grammargrasp.explore import summarize
    from grammargrasp.report import adaptation_table

    data = ROOT / "docs" / "data"
    records, settings = merge_runs([data / f / "records.jsonl" for f in folders])
    assert settings["split"] == "val" and "pose-knn-prior" in settings["agents"]
    table = adaptation_table(summarize(records, baselines=("pose-knn-prior", "pose-reanchored")))
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    for agent in candidates:
        line = next(x for x in table.splitlines() if x.startswith(f"| {agent} vs pose-knn-prior | all |"))
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert f"| {set_name} | `{agent}` | {_signed(cells[2])} | {_signed(cells[4])} |" in doc


def test_the_tuned_pose_validation_figures_come_from_the_committed_records():
    """docs/grasp-aware.md, the tuned-pose weights on validation set 2: the latent agents' records with
    those weights (renamed `-tuned`) beside the shipped weights' records on the same pairs give the doc's
    improvement rows."""
    import dataclasses

    from grammargrasp.explore import summarize
    from grammargrasp.explore.adapt import read_records
    from grammargrasp.report import adaptation_table

    data = ROOT / "docs" / "data"
    new = read_records(data / "val-tuned-pose" / "seed1" / "records.jsonl")
    old = read_records(data / "val-latent-spread" / "seed1" / "records.jsonl")
    assert (data / "val-tuned-pose" / "seed1" / "pairs.json").read_text().count('"name"') == 20
    tuned = [dataclasses.replace(r, agent=f"{r.agent}-tuned") for r in new]
    table = adaptation_table(summarize(tuned + old, baselines=("latent-transfer", "pose-reanchored")))
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    for baseline in ("latent-transfer", "pose-reanchored"):
        for kind in ("all", "gripper", "target"):
            line = next(x for x in table.splitlines()
                        if x.startswith(f"| latent-transfer-tuned vs {baseline} | {kind} |"))
            cells = [c.strip() for c in line.strip("|").split("|")]
            assert f"| `{baseline}` | {kind} | {_signed(cells[2])} | {_signed(cells[4])} |" in doc


@pytest.mark.parametrize("files, rows", [
    ([("val-tuned-pose/seed0", "-tuned"), ("val-latent-spread/seed0-v3", ""), ("val-latent-spread/seed0-reanch", "")],
     [("1", "latent-reanchored", "latent-transfer", "target"), ("1", "latent-transfer", "pose-reanchored", "all"),
      ("1", "latent-transfer", "pose-reanchored", "gripper"), ("1", "latent-transfer", "pose-reanchored", "target")]),
    ([("val-tuned-pose/seed1-reanchored", "-tuned"), ("val-tuned-pose/seed1", "-tuned"),
      ("val-latent-spread/seed1", "")],
     [("2", "latent-reanchored", "latent-transfer", "target")]),
])
def test_the_latent_reanchored_validation_figures_come_from_the_committed_records(files, rows):
    """docs/grasp-aware.md, `latent-reanchored` with the tuned weights: its rows are the report of the
    committed records, the tuned runs renamed `-tuned` beside the shipped weights' runs of the same pairs."""
    import dataclasses

    from grammargrasp.explore import summarize
    from grammargrasp.explore.adapt import read_records
    from grammargrasp.report import adaptation_table

    data = ROOT / "docs" / "data"
    records = [dataclasses.replace(r, agent=r.agent + suffix) for folder, suffix in files
               for r in read_records(data / folder / "records.jsonl")]
    table = adaptation_table(summarize(records, baselines=("pose-reanchored", "latent-transfer-tuned")))
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    for set_name, cand, base, kind in rows:
        c_name = f"{cand}-tuned"
        b_name = f"{base}-tuned" if base != "pose-reanchored" else base
        line = next(x for x in table.splitlines() if x.startswith(f"| {c_name} vs {b_name} | {kind} |"))
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert f"| {set_name} | `{cand}` vs `{base}` | {kind} | {_signed(cells[2])} | {_signed(cells[4])} |" in doc


def test_the_tuned_pose_held_out_table_comes_from_the_committed_records():
    """docs/grasp-aware.md, the held-out experiment with the tuned-pose weights (20 pairs of each change x 5
    seeds x 5 agents, cap 400): the committed records regenerate its table exactly."""
    from grammargrasp.explore import summarize
    from grammargrasp.explore.adapt import read_records
    from grammargrasp.report import adaptation_table

    records = read_records(ROOT / "docs" / "data" / "adapt-tuned-pose" / "records.jsonl")
    assert len(records) == 1000
    table = adaptation_table(summarize(records, baselines=("pose", "pose-reanchored", "pose-learned-start",
                                                           "pose-knn-prior")))
    assert table in (ROOT / "docs" / "grasp-aware.md").read_text()


def test_the_held_out_ceiling_table_comes_from_the_records_and_rules_out_the_gripper_goal_against_pose():
    """docs/grasp-aware.md: after gripper changes `pose` needs 28.5 episodes, and no run can take fewer
    than the window's 20, so no agent could beat it there by the paper's 35.8 %."""
    from grammargrasp.explore import summarize
    from grammargrasp.explore.adapt import read_records
    from grammargrasp.report import ceiling_table

    records = read_records(ROOT / "docs" / "data" / "adapt-tuned-pose" / "records.jsonl")
    assert min(r.phase2.reached_at for r in records if r.phase2 is not None and r.phase2.reached) == 20
    table = ceiling_table(summarize(records, baselines=("pose", "pose-reanchored", "pose-learned-start",
                                                        "pose-knn-prior")), window=20)
    assert "| pose | gripper | 28.5 | 29.7% | **no** |" in table
    assert table.count("**no**") == 1
    assert table in (ROOT / "docs" / "grasp-aware.md").read_text()


def test_the_tuned_pose_sweep_tables_come_from_the_committed_records():
    """docs/grasp-aware.md, `explore` over every class with the tuned-pose weights: the committed records
    regenerate sweep.md and the summary table in the doc; the pose runs are the second version's bytes."""
    import json

    from grammargrasp.sweep import summarize_sweep, sweep_markdown

    data = ROOT / "docs" / "data"
    lines = (data / "sweep-tuned" / "records.jsonl").read_text().splitlines()
    assert len(lines) == 144
    md = sweep_markdown(summarize_sweep([json.loads(x) for x in lines]))
    assert md.strip() == (data / "sweep-tuned" / "sweep.md").read_text().strip()
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    assert md.split("\n\n")[0] in doc and "| latent | 72 | 0.82 | 58 | 61 |" in doc
    pose = sorted(x for x in lines if '"space": "pose"' in x)
    assert pose == sorted(x for x in (data / "sweep-v2" / "records.jsonl").read_text().splitlines()
                          if '"space": "pose"' in x)


def test_the_test_split_design_comparison_comes_from_the_committed_records(tmp_path):
    """docs/design.md: the records of the test-split comparison (one part per class) rebuild compare.md
    and the doc's table; the design beats the best family on 2 of the 24 parts."""
    from grammargrasp.design.compare import read_records, report

    data = ROOT / "docs" / "data" / "design-compare-test"
    records = read_records(data / "records.jsonl")
    assert len(records) == 24 and len({r["class"] for r in records}) == 24
    s = report(records, tmp_path)
    assert (tmp_path / "compare.md").read_text() == (data / "compare.md").read_text()
    assert s["groups"]["all"]["beats_best_family"]["value"] == 2 / 24
    doc = (ROOT / "docs" / "design.md").read_text()
    assert all(line in doc for line in (data / "compare.md").read_text().splitlines()[:3])


def pose_like_rows() -> tuple[list[str], list[str]]:
    """The two tables of docs/grasp-aware.md's `latent-pose-like` section, from the committed records."""
    from grammargrasp.commands.adapt import merge_runs
    from grammargrasp.explore import summarize

    data = ROOT / "docs" / "data"
    agent_rows, imp_rows = [], []
    for name, seed in (("1", "seed0"), ("2", "seed1")):
        records, _ = merge_runs([data / "val-pose-like" / seed / "records.jsonl",
                                 data / "val-tuned-pose" / seed / "records.jsonl"])
        records = [r for r in records if r.agent in ("latent-pose-like", "latent-transfer")]
        s = summarize(records, baselines=("latent-transfer",))
        for agent in ("latent-transfer", "latent-pose-like"):
            a = s["agents"][agent]
            agent_rows.append(f"| {name} | `{agent}` | {a['all']['phase1_rmst_episodes']:.1f} | "
                              + " / ".join(f"{a[k]['phase2_rmst_episodes']:.1f}" for k in ("all", "gripper", "target"))
                              + f" | {a['all']['zero_shot_success']:.2f} | {a['all']['spread_mm']:.1f} mm, "
                              f"{a['all']['spread_deg']:.1f} deg |")
        for kind, v in s["improvement"]["latent-pose-like_vs_latent-transfer"].items():
            cells = [f"{100 * v[ph]['value']:+.1f} % [{100 * v[ph]['ci95_low']:+.1f}, {100 * v[ph]['ci95_high']:+.1f}]"
                     for ph in ("phase2", "phase1")]
            imp_rows.append(f"| {name} | {kind} | {cells[0]} | {cells[1]} |")
    return agent_rows, imp_rows


def test_the_pose_like_tables_come_from_the_committed_records():
    """docs/grasp-aware.md, `latent-pose-like` on the validation split: both tables rebuild from the records."""
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    agent_rows, imp_rows = pose_like_rows()
    assert len(agent_rows) == 4 and len(imp_rows) == 6
    for row in agent_rows + imp_rows:
        assert row in doc, row


def test_the_ae1_ablation_table_comes_from_the_committed_runs():
    """docs/autoencoders.md, "Ablation": the table is regenerated from each variant's committed log.csv,
    train.json and eval.json, in the manifest's order, with the paper's architecture first."""
    import json

    from grammargrasp.report import ablation_table

    folder = ROOT / "docs" / "data" / "ablation-ae1"
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["variants"][0] == {"name": "base", "flags": ""} and len(manifest["variants"]) >= 5
    table = ablation_table(folder)
    assert table in (ROOT / "docs" / "autoencoders.md").read_text()
    for v in manifest["variants"]:  # every variant was scored on the same 2,400 held-out samples
        assert json.loads((folder / v["name"] / "eval.json").read_text())["n_samples"] == 2400


@pytest.mark.parametrize("seed, set_name", [(0, "1"), (1, "2")])
def test_the_gated_validation_figures_come_from_the_committed_records(seed, set_name):
    """docs/grasp-aware.md, `latent-gated` on the validation split: each row against `latent-transfer` is the
    report of the committed records merged with `latent-transfer`'s on the same pairs."""
    from grammargrasp.commands.adapt import merge_runs
    from grammargrasp.explore import summarize
    from grammargrasp.report import adaptation_table

    data = ROOT / "docs" / "data"
    records, settings = merge_runs([data / "val-gated" / f"seed{seed}" / "records.jsonl",
                                    data / "val-tuned-pose" / f"seed{seed}" / "records.jsonl"])
    assert settings["split"] == "val" and settings["seed"] == seed
    table = adaptation_table(summarize(records, baselines=("latent-transfer",)))
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    for kind in ("all", "gripper", "target"):
        line = next(x for x in table.splitlines() if x.startswith(f"| latent-gated vs latent-transfer | {kind} |"))
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert f"| {set_name} | | {kind} | {_signed(cells[2])} | {_signed(cells[4])} |" in doc


def test_the_gated_validation_sweep_figures_come_from_the_committed_records():
    """docs/grasp-aware.md: the two validation sweeps' records give the doc's table rows and the run-by-run
    comparison, including the trapped part whose ungated runs never succeeded."""
    import json

    from grammargrasp.sweep import paired

    data = ROOT / "docs" / "data"
    gated, every = ([json.loads(x) for x in (data / d / "records.jsonl").read_text().splitlines()]
                    for d in ("sweep-val-gated", "sweep-val-every"))
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    _assert_sweep_rows(doc, ((gated, "latent", "latent, `--penalty-on success`"),
                             (every, "latent", "latent, `--penalty-on every`"), (every, "pose", "pose")))
    p = paired(gated, every, "latent", "latent")
    assert (p["only_a"], p["only_b"]) == (7, 2)
    lo, hi = p["interval"]
    assert f"{p['mean_difference']:+.1f} episodes [{lo:+.1f}, {hi:+.1f}]" in doc
    trapped = [r for r in every if r["target"] == 1674 and r["space"] == "latent"]
    assert len(trapped) == 3 and sum(r["success_rate"] == 0 for r in trapped) == 2


def test_the_gated_held_out_tables_come_from_the_committed_records():
    """docs/grasp-aware.md, `latent-gated` held out: its records merged with the tuned-pose experiment's (the
    same pairs) give the doc's agent and improvement rows; the sweeps give its reach figures and comparisons."""
    import json

    from grammargrasp.sweep import paired, summarize_sweep

    data = ROOT / "docs" / "data"
    table, doc = _held_out_table(("adapt-gated", "adapt-tuned-pose"), ("pose", "pose-reanchored", "pose-learned-start",
                                                                      "pose-knn-prior", "latent-transfer"), 1200)
    rows = [x for x in table.splitlines() if x.startswith(("| latent-gated |", "| latent-gated vs "))]
    assert len(rows) == 18
    for row in rows:
        assert row in doc, row

    def load(name):
        return [json.loads(x) for x in (data / name / "records.jsonl").read_text().splitlines()]

    gated, tuned, here = load("sweep-gated"), load("sweep-tuned"), load("sweep-every-here")
    assert round(summarize_sweep(gated)["spaces"]["latent"]["all"]["reach_rate"], 2) == 0.83
    assert round(summarize_sweep(here)["spaces"]["latent"]["all"]["reach_rate"], 2) == 0.85
    for other, (only_a, only_b), text in ((tuned, (6, 5), "+2.0 episodes [-6.6,\n  +11.1]"),
                                           (here, (4, 5), "+4.1 episodes [-4.0, +12.9]")):
        p = paired(gated, other, "latent", "latent")
        assert (p["only_a"], p["only_b"]) == (only_a, only_b)
        lo, hi = p["interval"]
        assert f"{p['mean_difference']:+.1f} episodes [{lo:+.1f}," in text and f"{hi:+.1f}]" in text
        assert text in doc


def test_the_design_starts_validation_comparison_comes_from_the_committed_records(tmp_path):
    """docs/design.md: the two validation comparisons (--starts proposal and families) rebuild their
    compare.md, and the doc's rows are their first rows."""
    from grammargrasp.design.compare import read_records, report

    doc = (ROOT / "docs" / "design.md").read_text()
    for start in ("proposal", "families"):
        data = ROOT / "docs" / "data" / "design-compare-val-starts" / start
        records = read_records(data / "records.jsonl")
        assert len(records) == 8 and {r["design"]["start"] == "proposal" for r in records} == {start == "proposal"}
        report(records, tmp_path / start)
        md = (tmp_path / start / "compare.md").read_text()
        assert md == (data / "compare.md").read_text()
        assert f"| `{start}` " + md.splitlines()[2] in doc


def test_the_aligned_validation_tables_come_from_the_committed_records():
    """docs/grasp-aware.md, `latent-aligned` on the validation split: each adapt row is the report of one set's
    two committed record files merged; the sweep rows and the run-by-run comparisons come from the sweeps."""
    import json

    from grammargrasp.commands.adapt import merge_runs
    from grammargrasp.explore import summarize
    from grammargrasp.report import adaptation_table
    from grammargrasp.sweep import paired

    data = ROOT / "docs" / "data"
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    want = [("latent-aligned", "latent-gated", ("all", "gripper", "target")),
            ("latent-aligned-carry", "latent-gated", ("all",)),
            ("latent-aligned", "latent-aligned-carry", ("target",)),
            ("latent-aligned-rebased", "latent-aligned-carry", ("gripper", "target"))]
    for seed, set_name in ((0, "1"), (1, "2")):
        records, settings = merge_runs([data / "val-rebased4" / f"seed{seed}" / "records.jsonl",
                                        data / "val-aligned4" / f"seed{seed}" / "records.jsonl"])
        assert settings["split"] == "val" and settings["seed"] == seed and settings["seeds"] == 4
        table = adaptation_table(summarize(records, baselines=("latent-gated", "latent-aligned-carry")))
        for cand, base, kinds in want:
            for kind in kinds:
                line = next(x for x in table.splitlines() if x.startswith(f"| {cand} vs {base} | {kind} |"))
                cells = [c.strip() for c in line.strip("|").split("|")]
                row = f"| {set_name} | `{cand}` vs `{base}` | {kind} | {_signed(cells[2])} | {_signed(cells[4])} |"
                assert row in doc, row

    def load(name):
        return [json.loads(x) for x in (data / name / "records.jsonl").read_text().splitlines()]

    aligned, here = load("sweep-val-aligned"), load("sweep-val-gated-here")
    _assert_sweep_rows(doc, ((aligned, "latent", "latent, `--latent-basis decoder`"),
                             (here, "latent", "latent, `--latent-basis axes` (`latent-gated`'s search)"),
                             (here, "pose", "pose")))
    for space, (only_a, only_b), text in (("latent", (8, 0), "**-31.1 episodes [-43.1, -19.3]**"),
                                          ("pose", (15, 0), "-39.8 episodes [-53.3, -26.9]")):
        p = paired(aligned, here, "latent", space)
        assert (p["only_a"], p["only_b"]) == (only_a, only_b)
        lo, hi = p["interval"]
        assert f"{p['mean_difference']:+.1f} episodes [{lo:+.1f}, {hi:+.1f}]" in text and text in doc


def test_the_aligned_held_out_tables_come_from_the_committed_records():
    """docs/grasp-aware.md, `latent-aligned` held out: its records (with `latent-gated` rerun beside it) merged
    with the tuned-pose experiment's give the doc's agent and improvement rows; the sweeps give its reach
    figures and run-by-run comparisons, which meet the issue's explore goals."""
    import json

    from grammargrasp.sweep import summarize_sweep

    data = ROOT / "docs" / "data"
    baselines = ("pose", "pose-reanchored", "pose-learned-start", "pose-knn-prior", "latent-gated")
    table, doc = _held_out_table(("adapt-aligned", "adapt-tuned-pose"), baselines, 1400)
    rows = [x for x in table.splitlines()
            if x.startswith(("| latent-aligned |", "| latent-gated |"))
            or any(x.startswith(f"| latent-aligned vs {b} |") for b in ("pose", "pose-reanchored", "pose-learned-start",
                                                                        "pose-knn-prior", "latent-gated"))]
    assert len(rows) == 6 + 15
    for row in rows:
        assert row in doc, row

    def load(name):
        return [json.loads(x) for x in (data / name / "records.jsonl").read_text().splitlines()]

    aligned, here = load("sweep-aligned"), load("sweep-gated-here")
    a = summarize_sweep(aligned)["spaces"]["latent"]["all"]
    pose = summarize_sweep(here)["spaces"]["pose"]["all"]
    assert a["reach_rate"] >= 0.95 and a["median_episodes_capped"] <= pose["median_episodes_capped"]
    _assert_sweep_rows(doc, ((aligned, "latent", "latent, `--latent-basis decoder` (the default basis)"),
                             (here, "latent", "latent, `--latent-basis axes`"), (here, "pose", "pose")))
    _assert_paired_in_doc(doc, aligned, ((here, "latent", (10, 0), "**-46.7 episodes [-59.9, -33.6]**"),
                                         (here, "pose", (8, 1), "-27.4 episodes [-40.7, -13.8]")))


def test_the_reopen_validation_rows_come_from_the_committed_records():
    """docs/grasp-aware.md, "Re-opening the spread": each row is the report of one set's three committed record
    files merged."""
    from grammargrasp.commands.adapt import merge_runs
    from grammargrasp.explore import summarize
    from grammargrasp.report import adaptation_table

    data = ROOT / "docs" / "data"
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    for seed, set_name in ((0, "1"), (1, "2")):
        records, settings = merge_runs([data / d / f"seed{seed}" / "records.jsonl"
                                        for d in ("val-reopen4", "val-rebased4", "val-aligned4")])
        assert settings["split"] == "val" and settings["seed"] == seed
        table = adaptation_table(summarize(records, baselines=("latent-aligned", "latent-gated")))
        for base, kinds in (("latent-aligned", ("all", "gripper", "target")), ("latent-gated", ("all",))):
            for kind in kinds:
                line = next(x for x in table.splitlines()
                            if x.startswith(f"| latent-aligned-reopen vs {base} | {kind} |"))
                cells = [c.strip() for c in line.strip("|").split("|")]
                row = f"| {set_name} | `{base}` | {kind} | {_signed(cells[2])} | {_signed(cells[4])} |"
                assert row in doc, row


def test_the_reopen_held_out_tables_come_from_the_committed_records():
    """docs/grasp-aware.md, `latent-aligned-reopen` held out: its records merged with the two earlier held-out
    experiments' give the doc's agent and improvement rows, which meet the goals against `pose` after target
    changes and against `pose-learned-start`, and miss the one against `pose-reanchored`."""
    low = _held_out_rows_in_doc(("adapt-reopen", "adapt-aligned", "adapt-tuned-pose"),
                                ("pose", "pose-reanchored", "pose-learned-start", "pose-knn-prior", "latent-aligned",
                                 "latent-gated"), 1600, "latent-aligned-reopen", ("latent-aligned-reopen",), 3 + 18)
    assert low("pose", "target") > 0 and low("pose-learned-start", "all") > 0 and low("pose-reanchored", "all") < 0


def _held_out_rows_in_doc(folders, baselines, runs, candidate, agents, count, tags=None):
    """Check that the merged held-out report's rows of ``agents`` and of ``candidate vs *`` (``count`` of them)
    are in docs/grasp-aware.md; -> low(baseline, kind): the lower end of that phase-2 interval."""
    import re

    table, doc = _held_out_table(folders, baselines, runs, tags)
    rows = [x for x in table.splitlines()
            if x.startswith(tuple(f"| {a} |" for a in agents) + (f"| {candidate} vs ",))]
    assert len(rows) == count
    for row in rows:
        assert row in doc, row

    def low(baseline: str, kind: str) -> float:
        line = next(x for x in rows if x.startswith(f"| {candidate} vs {baseline} | {kind} |"))
        return float(re.findall(r"-?\d+\.\d+", line.split("|")[3])[1])

    return low


def test_the_whitened_validation_rows_come_from_the_committed_records():
    """docs/grasp-aware.md, "Against pose-reanchored on the validation split": each row is the report of one
    set's three committed record files merged, with that row's one baseline."""
    from grammargrasp.commands.adapt import merge_runs
    from grammargrasp.explore import summarize
    from grammargrasp.report import adaptation_table

    data = ROOT / "docs" / "data"
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    for seed, set_name in ((0, "1"), (1, "2")):
        records, settings = merge_runs([data / d / f"seed{seed}" / "records.jsonl"
                                        for d in ("val-whitened4", "val-reopen4", "val-reanchored4")])
        assert settings["split"] == "val" and settings["seed"] == seed and len(records) == 240
        for cand, base in (("latent-aligned-reopen", "pose-reanchored"), ("latent-whitened", "latent-aligned-reopen"),
                           ("latent-whitened", "pose-reanchored")):
            table = adaptation_table(summarize(records, baselines=(base,)))
            for kind in ("all", "gripper", "target"):
                line = next(x for x in table.splitlines() if x.startswith(f"| {cand} vs {base} | {kind} |"))
                cells = [c.strip() for c in line.strip("|").split("|")]
                row = f"| {set_name} | `{cand}` vs `{base}` | {kind} | {_signed(cells[2])} | {_signed(cells[4])} |"
                assert row in doc, row


def test_the_full_reproductions_autoencoder_rows_come_from_its_committed_metrics():
    """docs/autoencoders.md, "Longer training": the 50-epoch rows are the reproduction's evaluate stage."""
    import json

    m = json.loads((ROOT / "docs" / "data" / "reproduce-full" / "ae_metrics.json").read_text())
    a1, a2, a3 = m["ae1"], m["ae2"], m["ae3"]
    assert all(v["split"] == "test" for v in m.values())
    rows = [
        f"| AE1, 50 epochs | {a1['iou']:.3f} | {a1['bbox_fill_iou']:.3f} | {a1['feature_iou']:.3f} | "
        f"{a1['probe_class_accuracy']:.3f} ({a1['probe_constant_accuracy']:.3f}) | "
        f"{100 * a1['mass_rel_error']:.1f} % / {a1['com_error_mm']:.2f} mm | |",
        f"| AE2, 50 epochs | {a2['iou']:.3f} | | | | | {a2['pose_error_mm']:.2f} mm, {a2['pose_error_deg']:.2f} deg "
        f"(medians {a2['pose_error_mm_median']:.2f} mm, {a2['pose_error_deg_median']:.2f} deg) |",
        f"| AE3 end to end, 50-epoch AE1/AE2 + 4,000 grasp pairs | {a3['target_iou']:.3f} | "
        f"{a3['target_bbox_fill_iou']:.3f} | {a3['target_feature_iou']:.3f} | {a3['z_c_probe_class_accuracy']:.3f} "
        f"({a3['z_c_probe_constant_accuracy']:.3f}) | {100 * a3['target_mass_rel_error']:.1f} % / "
        f"{a3['target_com_error_mm']:.2f} mm | {a3['pose_error_mm']:.2f} mm, {a3['pose_error_deg']:.1f} deg |",
    ]
    doc = (ROOT / "docs" / "autoencoders.md").read_text()
    for row in rows:
        assert row in doc, row
    assert f"AE3's latent accuracy is {a3['latent_accuracy']:.3f}" in doc


def test_the_full_reproductions_report_comes_from_its_committed_records():
    """docs/data/reproduce-full/report.md: Table I and the adaptation table rebuilt from the committed
    evaluate metrics and the 800 adaptation records (no simulation)."""
    import json

    from grammargrasp.commands.reproduce import table_one_figures
    from grammargrasp.explore import summarize
    from grammargrasp.explore.adapt import read_records
    from grammargrasp.report import adaptation_table, table_one

    d = ROOT / "docs" / "data" / "reproduce-full"
    records = read_records(d / "adapt" / "records.jsonl")
    assert len(records) == 800  # 20 pairs of each change x 5 seeds x 4 agents
    summary = summarize(records)
    report = (d / "report.md").read_text()
    assert adaptation_table(summary) in report
    assert table_one(table_one_figures(json.loads((d / "ae_metrics.json").read_text())), summary) in report
    times = json.loads((d / "state" / "stage_times.json").read_text())
    assert f"| total | {sum(times.values()):.0f} |" in report


def test_the_ae2_rotation_screen_comes_from_the_committed_runs():
    """docs/autoencoders.md, "AE2's rotation output, screened": rebuilt from each variant's committed files."""
    import json

    from grammargrasp.report import ablation_table

    folder = ROOT / "docs" / "data" / "ablation-ae2"
    manifest = json.loads((folder / "manifest.json").read_text())
    assert [v["name"] for v in manifest["variants"]] == ["quat-constant", "quat-cosine", "6d-constant", "6d-cosine"]
    assert ablation_table(folder, "ae2") in (ROOT / "docs" / "autoencoders.md").read_text()
    n = {json.loads((folder / v["name"] / "eval.json").read_text())["n_samples"] for v in manifest["variants"]}
    assert len(n) == 1  # every variant scored on the same held-out samples


def test_the_paper_size_ae2_rotation_rows_come_from_the_committed_runs():
    """docs/autoencoders.md, "AE2 with the 6d rotation output": the two 50-epoch rows, rebuilt from the committed
    run folders and test metrics; the 6d run's weights are the ones it scored, and both rows score the same
    held-out samples."""
    import json

    from grammargrasp.report import ablation_table

    folder = ROOT / "docs" / "data" / "ablation-ae2-full"
    assert ablation_table(folder, "ae2") in (ROOT / "docs" / "autoencoders.md").read_text()
    evals = [json.loads((folder / v / "eval.json").read_text()) for v in ("quat-constant", "6d-constant")]
    assert {e["n_samples"] for e in evals} == {7000}
    side = json.loads((folder / "6d-constant" / "ae2.json").read_text())
    assert side["architecture"]["rotation"] == "6d" and side["weights_sha256"] == _sha256(folder / "6d-constant"
                                                                                            / "ae2.safetensors")
    quat = json.loads((ROOT / "docs" / "data" / "reproduce-full" / "ae_metrics.json").read_text())["ae2"]
    assert evals[0]["pose_error_deg"] == quat["pose_error_deg"]  # the baseline, scored again, bit for bit


def test_the_paper_size_ae1_rows_come_from_the_committed_runs():
    """docs/autoencoders.md, "AE1 with strided stages and the feature weighted, at the paper's size": both rows
    rebuilt from the committed runs and test metrics; the baseline (the full reproduction's AE1) scored again bit
    for bit, the new run's weights the ones it scored, both on the same held-out samples."""
    from grammargrasp.report import ablation_table

    folder = ROOT / "docs" / "data" / "ablation-ae1-full"
    assert ablation_table(folder, "ae1") in (ROOT / "docs" / "autoencoders.md").read_text()
    evals = [json.loads((folder / v / "eval.json").read_text()) for v in ("maxpool-50", "strided-fw4")]
    assert evals[0]["n_samples"] == evals[1]["n_samples"] > 10_000
    full = json.loads((ROOT / "docs" / "data" / "reproduce-full" / "ae_metrics.json").read_text())["ae1"]
    assert evals[0]["iou"] == full["iou"]
    for run in ("strided-fw4", "strided-fw4-50"):
        side = json.loads((folder / run / "ae1.json").read_text())
        assert (side["training"]["downsample"], side["training"]["feature_weight"]) == ("strided", 4.0)
        assert side["weights_sha256"] == _sha256(folder / run / "ae1.safetensors")
    # the 50-epoch run continues the 25-epoch one: the same first 25 rows of its log
    short, long = ((folder / run / "log.csv").read_text().splitlines() for run in ("strided-fw4", "strided-fw4-50"))
    assert len(short) == 26 and long[:26] == short and len(long) == 51


def test_the_target_rows_screen_comes_from_the_committed_runs():
    """docs/autoencoders.md, "AE3 on every target": the validation rows rebuilt from the committed run folders
    and metrics (the default's row from its own training folder), the held-out figures from the test-split
    JSON, and the committed weights are the ones the screen and the test split scored."""
    from grammargrasp.report import ablation_table

    folder = ROOT / "docs" / "data" / "val-target-rows"
    doc = (ROOT / "docs" / "autoencoders.md").read_text()
    assert ablation_table(folder, "ae3") in doc
    evals = {v: json.loads((folder / v / "eval.json").read_text()) for v in ("tuned-pose-6d", "rows-256")}
    assert evals["rows-256"]["target_iou"] > evals["tuned-pose-6d"]["target_iou"]
    side = json.loads((folder / "rows-256" / "ae3.json").read_text())
    assert side["training"]["target_rows"] == 256 and side["weights_sha256"] == _sha256(folder / "rows-256"
                                                                                          / "ae3.safetensors")
    test = json.loads((folder / "test-rows-256" / "ae3_test.json").read_text())
    head = json.loads((folder / "test-rows-256" / "head_test.json").read_text())
    default = json.loads((ROOT / "docs" / "data" / "eval-tuned-pose-6d" / "ae3_test.json").read_text())
    assert f"target IoU **{test['target_iou']:.3f}** against the default's {default['target_iou']:.3f}" in doc
    assert f"The head's AUC\n  is {head['head_auc']:.3f}" in doc
    assert f"within {head['ae3_pose_mm']:.2f} mm and {head['ae3_pose_deg']:.1f} deg" in doc
    wide = folder / "test-latent-48-rows-256"
    test, head = (json.loads((wide / f).read_text()) for f in ("ae3_test.json", "head_test.json"))
    assert f"target IoU **{test['target_iou']:.3f}** against the default's {default['target_iou']:.3f}" in doc
    assert f"latent accuracy {test['latent_accuracy']:.3f} ({default['latent_accuracy']:.3f})" in doc
    assert f"The head's AUC is\n  {head['head_auc']:.3f}" in doc
    assert f"within\n  {head['ae3_pose_mm']:.2f} mm and {head['ae3_pose_deg']:.1f} deg" in doc
    assert test["target_iou"] > json.loads((folder / "test-rows-256" / "ae3_test.json").read_text())["target_iou"]


def test_the_class_ceiling_comes_from_the_committed_runs():
    """docs/autoencoders.md, "the supervised ceiling": the table rebuilt from the class-only runs, the figures the
    text quotes are theirs, and the ceiling on the paper-size split stays far below the probe goal of 0.90."""
    from grammargrasp.report import ablation_table

    folder = ROOT / "docs" / "data" / "class-ceiling"
    doc = (ROOT / "docs" / "autoencoders.md").read_text()
    assert ablation_table(folder, "classes") in doc
    ev = {v: json.loads((folder / v / "eval.json").read_text())
          for v in ("paper-size", "targets24k", "fn100-4k", "fn100-12k")}
    for v in ev.values():
        assert v["class_only"] is True and "iou" not in v
    paper = ev["paper-size"]
    assert f"names it for {100 * paper['class_head_accuracy']:.1f} % of the held-out samples" in doc
    assert f"The probe of its z_T scores the same, {100 * paper['probe_class_accuracy']:.1f} %" in doc
    assert f"reach {100 * ev['fn100-4k']['class_head_accuracy']:.1f} % at 4,000 parts" in doc
    big = ev["fn100-12k"]
    assert (f"**{100 * big['class_head_accuracy']:.1f} %** at 12,000 parts "
            f"(probe {100 * big['probe_class_accuracy']:.1f} %") in doc
    assert max(paper["class_head_accuracy"], paper["probe_class_accuracy"]) < 0.5  # far below the goal, 0.90
    fine = {v: json.loads((folder / v / "eval.json").read_text()) for v in ("fn100-4k-32", "fn100-12k-32")}
    assert all(v["class_only"] for v in fine.values())
    assert json.loads((folder / "fn100-12k-32" / "config.json").read_text())["data"].endswith("fn100-12k-32.h5")
    big32 = fine["fn100-12k-32"]
    assert (f"**{100 * big32['class_head_accuracy']:.1f} %** at 12,000 parts (probe "
            f"{100 * big32['probe_class_accuracy']:.1f} %") in doc.replace("\n  ", " ")
    assert big32["class_head_accuracy"] > big["class_head_accuracy"] + 0.1  # the finer grid holds more of the class
    fn = ROOT / "docs" / "data" / "ablation-ae1-fn100"
    assert ablation_table(fn, "ae1") in doc
    fn32 = ROOT / "docs" / "data" / "ablation-ae1-fn100-32"  # the class term at 32^3 on 12,000 parts
    assert ablation_table(fn32, "ae1") in doc
    at32 = json.loads((fn32 / "strided-fw4-cls1-32" / "eval.json").read_text())
    assert json.loads((fn32 / "strided-fw4-cls1-32" / "config.json").read_text())["class_weight"] == 1
    assert at32["probe_class_accuracy"] >= big32["probe_class_accuracy"] - 0.02  # at its data's ceiling
    assert f"**The probe reads {100 * at32['probe_class_accuracy']:.1f} % of the 24 classes from z_T**" in doc
    plain, cls = (json.loads((fn / v / "eval.json").read_text()) for v in ("strided-fw4", "strided-fw4-cls1"))
    assert (f"**The class term brings the probe to {cls['probe_class_accuracy']:.3f}, the ceiling's "
            f"{ev['fn100-4k']['probe_class_accuracy']:.3f} on the same data**, against "
            f"{plain['probe_class_accuracy']:.3f}") in doc
    assert cls["probe_class_accuracy"] > plain["probe_class_accuracy"] + 0.1
    by_class = paper["class_head_accuracy_by_class"]
    for name in ("through_hole", "chamfer", "circular_end_pocket", "rectangular_pocket"):
        assert f"{name} {by_class[name]:.2f}" in doc, name


def _sha256(path) -> str:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_the_equal_episodes_design_comparison_comes_from_the_committed_records(tmp_path):
    """docs/design.md, "At equal episodes": the design with 320 candidates against the families with 40
    each rebuilds compare.md and the doc's row; only the design differs from the `proposal` run."""
    from grammargrasp.design.compare import read_records, report

    data = ROOT / "docs" / "data" / "design-compare-val-equal"
    records = read_records(data / "records.jsonl")
    assert len(records) == 8 and all(r["settings"]["design_budget"] == 320 for r in records)
    assert {r["design"]["candidates"] for r in records} == {320}
    report(records, tmp_path)
    md = (tmp_path / "compare.md").read_text()
    assert md == (data / "compare.md").read_text() and "the design searched 320 candidates" in md
    assert md.splitlines()[2] in (ROOT / "docs" / "design.md").read_text()
    base = {r["sample"]: r for r in read_records(ROOT / "docs" / "data" / "design-compare-val-starts" / "proposal"
                                                 / "records.jsonl")}
    assert all(r["families"] == base[r["sample"]]["families"] and r["random"] == base[r["sample"]]["random"]
               for r in records)
    assert sum(r["design"]["objective"] > base[r["sample"]]["design"]["objective"] for r in records) == 8


def test_the_equal_episodes_families_start_comparison_comes_from_the_committed_records(tmp_path):
    """docs/design.md, "At equal episodes, starting from the families": 320 candidates set out from the best of the
    starts rebuild compare.md and the doc's row; the families and random designs are those of the proposal's run,
    and the design beats the best family on fewer parts than from the proposal alone (3 against 4 of 8)."""
    from grammargrasp.design.compare import read_records, report

    data = ROOT / "docs" / "data" / "design-compare-val-equal-families"
    records = read_records(data / "records.jsonl")
    assert len(records) == 8 and all(r["settings"]["design"]["starts"] == "families" for r in records)
    assert {r["design"]["candidates"] for r in records} == {320}
    report(records, tmp_path)
    md = (tmp_path / "compare.md").read_text()
    assert md == (data / "compare.md").read_text()
    assert md.splitlines()[2] in (ROOT / "docs" / "design.md").read_text()
    base = {r["sample"]: r for r in read_records(ROOT / "docs" / "data" / "design-compare-val-equal" / "records.jsonl")}
    assert all(r["families"] == base[r["sample"]]["families"] for r in records)

    def wins(rs):
        return sum(r["design"]["objective"] > r["families"][r["best_family"]]["objective"] for r in rs)
    assert (wins(records), wins(base.values())) == (3, 4)


def test_the_test_split_comparison_at_equal_episodes_comes_from_the_committed_records(tmp_path):
    """docs/design.md, "The test-split comparison at equal episodes": the 24 parts with the design at 320
    candidates rebuild compare.md and the doc's row; the design beats the best family on 12 of them, and
    the families' and random designs' objectives are those of the 40-candidate run on 23 of the 24 parts."""
    from grammargrasp.design.compare import read_records, report

    data = ROOT / "docs" / "data" / "design-compare-test-equal"
    records = read_records(data / "records.jsonl")
    assert len(records) == 24 and len({r["class"] for r in records}) == 24
    assert {r["design"]["candidates"] for r in records} == {320}
    s = report(records, tmp_path)
    md = (tmp_path / "compare.md").read_text()
    assert md == (data / "compare.md").read_text() and "the design searched 320 candidates" in md
    assert all(line in (ROOT / "docs" / "design.md").read_text() for line in md.splitlines()[:3])
    assert s["groups"]["all"]["beats_best_family"]["value"] == 12 / 24
    base = {r["sample"]: r for r in read_records(ROOT / "docs" / "data" / "design-compare-test" / "records.jsonl")}
    same = [all(r["families"][f]["objective"] == base[r["sample"]]["families"][f]["objective"] for f in r["families"])
            and r["random"]["objective"] == base[r["sample"]]["random"]["objective"] for r in records]
    parted = [r["class"] for r, ok in zip(records, same, strict=True) if not ok]
    assert sum(same) == 23 and parted == ["rectangular_blind_slot"]


def screen_rows(sources: dict[str, tuple[Path, Path]], base: str) -> tuple[list[str], list[str]]:
    """A validation screen's two tables (docs/grasp-aware.md): each weights' sweep row, and
    `latent-aligned-reopen` with each weights over both validation sets (set 1 = seed 0, set 2 = seed 1;
    pairs prefixed by their set) against the same agent with the ``base`` weights, then each one's RMST.
    ``sources``: label -> (sweep folder, adapt folder holding ``seed{0,1}/``), in the tables' order."""
    import dataclasses

    from grammargrasp.explore import summarize
    from grammargrasp.explore.adapt import read_records

    sweep_rows = []
    for label, (sweep, _) in sources.items():
        a = json.loads((sweep / "summary.json").read_text())["spaces"]["latent"]["all"]
        sweep_rows.append(f"| {label} | {a['runs']} | {a['reach_rate']:.2f} | {a['median_episodes_to_80']:.0f} | "
                          f"{a['median_episodes_capped']:.0f} | {a['mean_episodes_capped']:.1f} |")
    records = [dataclasses.replace(r, agent=label, pair=f"s{s}-{r.pair}") for label, (_, adapt) in sources.items()
               for s in (0, 1) for r in read_records(adapt / f"seed{s}" / "records.jsonl")]
    s = summarize(records, baselines=(base,))
    rows = []
    for label in sources:
        if label == base:
            continue
        for kind, v in s["improvement"][f"{label}_vs_{base}"].items():
            cells = [f"{100 * v[ph]['value']:+.1f} % [{100 * v[ph]['ci95_low']:+.1f}, {100 * v[ph]['ci95_high']:+.1f}]"
                     for ph in ("phase2", "phase1")]
            rows.append(f"| {label} | {kind} | {cells[0]} | {cells[1]} |")
    for label in sources:
        a = s["agents"][label]
        phase2 = " / ".join(f"{a[k]['phase2_rmst_episodes']:.1f}" for k in ("all", "gripper", "target"))
        rows.append(f"| {label} | RMST | {phase2} | {a['all']['phase1_rmst_episodes']:.1f} "
                    f"(zero-shot {a['all']['zero_shot_success']:.2f}) |")
    return sweep_rows, rows


def assert_screen_in_doc(sources: dict[str, tuple[Path, Path]], base: str = "tuned-pose-6d") -> None:
    """Every row of :func:`screen_rows` of ``sources`` is a line of docs/grasp-aware.md, and every sweep ran on
    the validation split."""
    sweep_rows, rows = screen_rows(sources, base)
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    for line in sweep_rows + rows:
        assert line in doc, line
    for sweep, _ in sources.values():
        assert json.loads((sweep / "settings.json").read_text())["split"] == "val"


def test_the_6d_validation_screen_comes_from_the_committed_records():
    data = ROOT / "docs" / "data" / "val-6d"
    sources = {label: (data / f"sweep-{w}", data / f"adapt-{w}")
               for w, label in {"base": "tuned-pose", "A": "6d AE2", "B": "tuned-pose-6d"}.items()}
    sweep_rows, rows = screen_rows(sources, "tuned-pose")
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    for line in sweep_rows + rows:
        assert line in doc, line


def test_the_target_rows_agent_screen_comes_from_the_committed_records():
    """docs/grasp-aware.md, "AE3 on every target: the agent screen": the validation sweep and both adapt sets
    of `--target-rows 256` against the committed `tuned-pose-6d` ones; no interval of the screen excludes 0."""
    v6, vt = ROOT / "docs" / "data" / "val-6d", ROOT / "docs" / "data" / "val-target-rows"
    assert_screen_in_doc({"tuned-pose-6d": (v6 / "sweep-B", v6 / "adapt-B"),
                          "`--target-rows 256`": (vt / "sweep-T", vt / "adapt-T")})


def test_the_wider_z_c_agent_screen_comes_from_the_committed_records():
    """docs/grasp-aware.md, "A wider z_C": the validation sweep and both adapt sets of `--target-rows 256
    --latent 48` and `--latent 64` against the committed `tuned-pose-6d` ones, and the committed weights are
    the 48-wide z_C they ran."""
    v6, vt = ROOT / "docs" / "data" / "val-6d", ROOT / "docs" / "data" / "val-target-rows"
    sweep_rows, rows = screen_rows({"tuned-pose-6d": (v6 / "sweep-B", v6 / "adapt-B"),
                                    "`--target-rows 256 --latent 48`": (vt / "sweep-TL48", vt / "adapt-TL48"),
                                    "`--target-rows 256 --latent 64`": (vt / "sweep-TL64", vt / "adapt-TL64")},
                                   "tuned-pose-6d")
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    for line in sweep_rows + rows:
        assert line in doc, line
    for sweep in ("sweep-TL48", "sweep-TL64"):
        assert json.loads((vt / sweep / "settings.json").read_text())["split"] == "val"
    side = json.loads((vt / "latent-48-rows-256" / "ae3.json").read_text())
    assert side["architecture"]["ae3"]["latent"] == 48 and side["training"]["target_rows"] == 256
    assert side["weights_sha256"] == _sha256(vt / "latent-48-rows-256" / "ae3.safetensors")


def test_the_6d_held_out_tables_come_from_the_committed_records():
    """docs/grasp-aware.md, the held-out run with `tuned-pose-6d`: its records, tagged, merged with the earlier
    held-out experiments' give the doc's agent and improvement rows, which beat `pose-reanchored` and
    `pose-learned-start` with intervals above 0; the sweep's rows and run-by-run comparisons are the records'."""

    low = _held_out_rows_in_doc(("adapt-6d", "adapt-reopen", "adapt-tuned-pose"),
                                ("pose", "pose-reanchored", "pose-learned-start@6d", "pose-learned-start",
                                 "pose-knn-prior", "latent-aligned-reopen"), 1600, "latent-aligned-reopen@6d",
                                ("latent-aligned-reopen@6d", "pose-learned-start@6d"), 6 + 18, tags=("6d", "-", "-"))
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    assert low("pose-reanchored", "all") > 0 and low("pose-learned-start@6d", "all") > 0 and low("pose", "target") > 0

    six, aligned, here = (_sweep_records(n) for n in ("sweep-6d", "sweep-aligned", "sweep-gated-here"))
    _assert_sweep_rows(doc, ((six, "latent", "latent, `tuned-pose-6d`"), (aligned, "latent", "latent, `tuned-pose`"),
                             (here, "pose", "pose")))
    _assert_paired_in_doc(doc, six, ((aligned, "latent", (2, 4), "+3.3 episodes [-9.8, +16.9]"),
                                     (here, "pose", (9, 4), "-24.2 episodes [-39.2, -9.4]")))


def test_the_every_size_held_out_run_comes_from_the_committed_records():
    """docs/grasp-aware.md, the held-out run with `every-size`: its records, tagged and merged with the committed
    held-out ones, give the doc's rows; the same test pairs as the tuned-pose-6d run; it misses the
    `pose-reanchored` goal the default meets, which is why the default stays; the sweep's rows are its records'."""

    data = ROOT / "docs" / "data"
    low = _held_out_rows_in_doc(("adapt-every-size", "adapt-6d", "adapt-tuned-pose"),
                                ("pose", "pose-reanchored", "pose-learned-start@es", "pose-learned-start@6d",
                                 "latent-aligned-reopen@6d"), 1800, "latent-aligned-reopen@es",
                                ("latent-aligned-reopen@es", "pose-learned-start@es"), 6 + 15, tags=("es", "6d", "-"))
    assert low("pose-reanchored", "all") < 0 < low("pose-learned-start@es", "all")
    misses = collections.Counter(
        r["pair"] for r in map(json.loads, (data / "adapt-every-size" / "records.jsonl").read_text().splitlines())
        if r["agent"] == "latent-aligned-reopen" and r["kind"] == "gripper" and r["phase2"]
        and r["phase2"]["reached_at"] is None)  # "7 of the 8 are on two of the 20 pairs (4 of 5 seeds, 3 of 5)"
    assert sorted(misses.values(), reverse=True) == [4, 3, 1]
    pairs = [json.loads((data / f / "pairs.json").read_text()) for f in ("adapt-every-size", "adapt-6d")]
    assert pairs[0]["pairs"] == pairs[1]["pairs"] and pairs[0]["pools"] == pairs[1]["pools"]

    es, six, here = (_sweep_records(n) for n in ("sweep-every-size", "sweep-6d", "sweep-gated-here"))
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    _assert_sweep_rows(doc, ((es, "latent", "latent, first `every-size` (SI)"),
                             (six, "latent", "latent, `tuned-pose-6d`")))
    _assert_paired_in_doc(doc, es, ((six, "latent", (4, 6), "-2.2 episodes [-17.4, +13.0]"),
                                    (here, "pose", (6, 3), "-26.4 episodes [-38.8, -13.8]")))


def test_the_log_scales_every_size_held_out_run_comes_from_the_committed_records():
    """docs/grasp-aware.md, the held-out run with `every-size` (the --log-scales AE1): its rows from the records,
    merged with the committed held-out ones; the same test pairs; it beats `pose-reanchored` and
    `pose-learned-start` with intervals above 0; the sweep reaches 80 % on at least 95 % of the runs."""
    from grammargrasp.sweep import summarize_sweep

    data = ROOT / "docs" / "data"
    low = _held_out_rows_in_doc(("adapt-every-size-log", "adapt-every-size", "adapt-6d", "adapt-tuned-pose"),
                                ("pose", "pose-reanchored", "pose-learned-start@log", "latent-aligned-reopen@6d",
                                 "latent-aligned-reopen@es"), 2200, "latent-aligned-reopen@log",
                                ("latent-aligned-reopen@log", "pose-learned-start@log"), 6 + 15,
                                tags=("log", "es", "6d", "-"))
    assert low("pose-reanchored", "all") > 0 and low("pose-learned-start@log", "all") > 0 and low("pose", "target") > 0
    pairs = [json.loads((data / f / "pairs.json").read_text()) for f in ("adapt-every-size-log", "adapt-6d")]
    assert pairs[0]["pairs"] == pairs[1]["pairs"] and pairs[0]["pools"] == pairs[1]["pools"]
    assert pairs[0]["settings"]["weights"] == hashlib.sha256(
        (ROOT / "src" / "grammargrasp" / "weights" / "ae3-every-size.safetensors").read_bytes()).hexdigest()

    log, six, here = (_sweep_records(n) for n in ("sweep-every-size-log", "sweep-6d", "sweep-gated-here"))
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    _assert_sweep_rows(doc, ((log, "latent", "latent, `every-size`"),))
    assert summarize_sweep(log)["spaces"]["latent"]["all"]["reach_rate"] >= 0.95
    _assert_paired_in_doc(doc, log, ((six, "latent", (4, 2), "-8.6 episodes [-21.0, +3.8]"),
                                     (here, "pose", (9, 2), "-32.7 episodes [-46.3, -19.4]")))
    ae3, head = (json.loads((data / "eval-every-size" / f).read_text()) for f in ("ae3_test.json", "head_test.json"))
    default = json.loads((data / "eval-tuned-pose-6d" / "ae3_test.json").read_text())
    assert f"IoU {ae3['target_iou']:.3f} (`tuned-pose-6d`: {default['target_iou']:.3f})" in doc.replace("\n  ", " ")
    assert f"mass within {100 * ae3['target_mass_rel_error']:.1f} %" in doc
    assert f"AUC {head['head_auc']:.3f} against {head['raw_pose_auc']:.3f}" in doc and head["head_beats_raw_pose"]
    assert f"within {head['ae3_pose_mm']:.2f} mm and {head['ae3_pose_deg']:.1f} deg" in doc


def test_the_every_size_ae1_comes_from_the_committed_records():
    """docs/autoencoders.md, "Every part size that fits the grid": the table rebuilt from the committed
    evaluations, each set scored on the same samples by every AE1; the two earlier AE1s' default-set figures
    are their committed eval.json bit for bit; the wide set's make-up is its command's summary; the committed
    weights are the ones scored, and the screened AE3 (docs/grasp-aware.md) holds the 50-epoch one."""
    from grammargrasp.report import transfer_table

    folder = ROOT / "docs" / "data" / "ae1-wide"
    doc = (ROOT / "docs" / "autoencoders.md").read_text()
    assert transfer_table(folder) in doc
    manifest = json.loads((folder / "manifest.json").read_text())
    for s in manifest["sets"]:
        sizes = {json.loads((folder / m["name"] / f"{s['name']}.json").read_text())["n_samples"]
                 for m in manifest["models"]}
        assert len(sizes) == 1, (s, sizes)
    full = ROOT / "docs" / "data" / "ablation-ae1-full"
    for name, committed in (("shipped", "maxpool-50"), ("strided-fw4-50", "strided-fw4-50")):
        assert (json.loads((folder / name / "targets16.json").read_text())
                == json.loads((full / committed / "eval.json").read_text()))
    poses = json.loads((folder / "wide16-summary.json").read_text())["poses"]
    assert [round(v) for v in poses["size_mm"]] == [34, 110] and f"{100 * poses['axis_aligned']:.1f} %" in doc
    by_band = {int(b["size_mm"][0]): round(100 * b["axis_aligned"]) for b in poses["bands"]}
    assert all(by_band[lo] == 0 for lo in (30, 40, 50, 60)) and by_band[100] == 95
    for run in ("wide-fw4", "wide-fw4-75", "wide-log-50"):
        side = json.loads((folder / run / "ae1.json").read_text())
        assert side["weights_sha256"] == _sha256(folder / run / "ae1.safetensors")
        rng = side["training_range"]  # the range the import warning will name (docs: 34-110 mm, 14 g to 1.6 kg)
        assert [round(1e3 * v) for v in rng["size_m"]] == [34, 110]
        assert [round(1e3 * v) for v in rng["mass_kg"]] == [14, 1642]
    ae3 = json.loads((folder / "ae3-wide" / "ae3.json").read_text())
    assert ae3["ae1_sha256"] == json.loads((folder / "wide-fw4" / "ae1.json").read_text())["weights_sha256"]


def test_the_log_scales_screen_comes_from_the_committed_records():
    """docs/autoencoders.md, "Mass and inertia in log space": the validation table rebuilt from the records; the
    two runs differ in --log-scales alone, ran the same epochs, and were scored on the validation split."""
    from grammargrasp.report import transfer_table

    folder = ROOT / "docs" / "data" / "ae1-wide" / "log-scales"
    doc = (ROOT / "docs" / "autoencoders.md").read_text()
    assert transfer_table(folder) in doc and transfer_table(folder).startswith("| validation set |")
    z, log = (json.loads((folder / m / "config.json").read_text()) for m in ("wide-z10", "wide-log-10"))
    assert {k for k in z if z[k] != log[k]} == {"log_scales", "out"} and log["log_scales"] and z["epochs"] == 10
    for m in ("wide-z10", "wide-log-10"):
        with open(folder / m / "log.csv") as f:
            assert len(f.readlines()) == 11
        minutes = sum(float(line.split(",")[7]) for line in (folder / m / "log.csv").read_text().splitlines()[1:]) / 60
        assert f"# {minutes:.1f} min here" in doc
        side = json.loads((folder / m / "ae1.json").read_text())
        assert side["normalisation"].get("log_columns", []) == ([0, 4, 5, 6] if m == "wide-log-10" else [])
    # the 50-epoch log run continues the 10-epoch one row for row; its committed weights are the ones scored
    # (their sidecar's validation figures are the wide set's); the 50-epoch SI row is wide-fw4's 50 epochs
    wide = folder.parent
    ten, fifty = ((wide / d / "log.csv").read_text().splitlines() for d in ("log-scales/wide-log-10", "wide-log-50"))
    assert len(fifty) == 51 and fifty[:11] == ten
    side = json.loads((wide / "wide-log-50" / "ae1.json").read_text())
    ev = json.loads((folder / "wide-log-50" / "wide16.json").read_text())
    assert side["epoch"] == 50 and side["training"]["log_scales"] and side["metrics"]["iou"] == ev["iou"]
    assert len((wide / "wide-fw4" / "log.csv").read_text().splitlines()) == 51  # 50 epochs (best: 48)
    # the 75-epoch log run resumes the committed 50-epoch state row for row (the resume is bit-identical, so
    # its command remakes the weights, which are not committed); its sidecar's validation figures are the row's
    seventy = (wide / "wide-log-75" / "log.csv").read_text().splitlines()
    assert len(seventy) == 76 and seventy[:51] == fifty
    side = json.loads((wide / "wide-log-75" / "ae1.json").read_text())
    ev = json.loads((folder / "wide-log-75" / "wide16.json").read_text())
    assert side["epoch"] == 74 and side["metrics"]["iou"] == ev["iou"] and ev["split"] == "val"  # best of 75
    minutes = sum(float(line.split(",")[7]) for line in fifty[11:]) / 60
    assert f"# {minutes:.1f} min more here" in doc


def test_the_every_size_ae1_agent_screen_comes_from_the_committed_records():
    """docs/grasp-aware.md, "AE1 trained on every part size": the validation sweep and both adapt sets against
    the committed `tuned-pose-6d` ones."""
    v6, w = ROOT / "docs" / "data" / "val-6d", ROOT / "docs" / "data" / "ae1-wide"
    base = {"tuned-pose-6d": (v6 / "sweep-B", v6 / "adapt-B")}
    assert_screen_in_doc(base | {"AE1 of every size": (w / "sweep-val", w / "adapt-val")})
    assert_screen_in_doc(base | {"AE1 and grasps of every size": (w / "sweep-val-g", w / "adapt-val-g")})
    assert_screen_in_doc(base | {"AE1 and 1,536 graspable pairs of every size": (w / "sweep-val-g2300",
                                                                             w / "adapt-val-g2300")})
    assert_screen_in_doc(base | {"AE1 of every size, 75 epochs": (w / "sweep-val-75", w / "adapt-val-75")})
    assert_screen_in_doc(base | {"AE1 of every size, 50 epochs, `--log-scales`": (w / "sweep-val-log",
                                                                              w / "adapt-val-log")})
    log75 = {"AE1 of every size, 75 epochs, `--log-scales`": (w / "sweep-val-log75", w / "adapt-val-log75")}
    assert_screen_in_doc(base | log75)
    _, vs_default = screen_rows({"every-size": (w / "sweep-val-log", w / "adapt-val-log"),
                                 "75 epochs": (w / "sweep-val-log75", w / "adapt-val-log75")}, "every-size")
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    assert all(r in doc for r in vs_default if r.startswith("| 75 epochs | ") and "RMST" not in r)
    side75 = json.loads((w / "ae3-wlog75" / "ae3.json").read_text())  # on the resumed AE1 (its weights: its command)
    assert side75["ae1_sha256"] == json.loads((w / "wide-log-75" / "ae1.json").read_text())["weights_sha256"]
    e75 = json.loads((w / "ae3-wlog75" / "eval.json").read_text())
    assert e75["split"] == "val" and f"IoU {e75['target_iou']:.3f} against" in doc
    m75 = side75["metrics"]
    assert f"within {m75['pose_error_mm']:.2f} mm and {m75['pose_error_deg']:.1f} deg" in doc.replace("\n  ", " ")
    more = json.loads((w / "grasps-wide2300" / "summary.json").read_text())
    assert (more["ungraspable_pairs"], more["all"]["pairs"], more["all"]["pairs_with_a_success"]) == (764, 1536, 1278)
    doc = (ROOT / "docs" / "grasp-aware.md").read_text()
    for seed in (0, 1):  # the same validation tasks as the default's screen
        pairs = [json.loads((d / f"seed{seed}" / "pairs.json").read_text())["pairs"]
                 for d in (v6 / "adapt-B", w / "adapt-val", w / "adapt-val-g", w / "adapt-val-g2300",
                           w / "adapt-val-75", w / "adapt-val-log", w / "adapt-val-log75")]
        assert all(p == pairs[0] for p in pairs)
    grasps = json.loads((w / "grasps-wide" / "summary.json").read_text())
    counts = (grasps["ungraspable_pairs"], grasps["all"]["pairs"], grasps["all"]["pairs_with_a_success"])
    assert counts == (490, 1010, 835)
    assert f"{100 * grasps['all']['positive_rate']:.1f} % of the {grasps['episodes']:,} candidates" in doc
    side = json.loads((w / "ae3-wideg" / "ae3.json").read_text())
    assert side["ae1_sha256"] == json.loads((w / "wide-fw4-75" / "ae1.json").read_text())["weights_sha256"]
    assert f"{side['metrics']['pose_error_mm']:.2f} mm and {side['metrics']['pose_error_deg']:.1f} deg" in doc
    side = json.loads((w / "ae3-wide75" / "ae3.json").read_text())  # the 75-epoch AE1, the default grasp data
    assert side["ae1_sha256"] == json.loads((w / "wide-fw4-75" / "ae1.json").read_text())["weights_sha256"]
    assert json.loads((w / "ae3-wide75" / "config.json").read_text())["grasps"] == "grasps1500.h5"
    m, e = side["metrics"], json.loads((w / "ae3-wide75" / "eval.json").read_text())
    assert f"head AUC {m['head_auc']:.3f}" in doc
    assert f"within {m['pose_error_mm']:.2f} mm and {m['pose_error_deg']:.1f} deg" in doc
    assert f"IoU {e['target_iou']:.3f}" in doc and f"mass error of {100 * e['target_mass_rel_error']:.1f} %" in doc
    side = json.loads((w / "ae3-wlog" / "ae3.json").read_text())  # the 50-epoch log-scales AE1, default grasps
    assert side["ae1_sha256"] == json.loads((w / "wide-log-50" / "ae1.json").read_text())["weights_sha256"]
    e2 = json.loads((w / "ae3-wlog" / "eval.json").read_text())
    assert f"mass within {100 * e2['target_mass_rel_error']:.1f} %" in doc
    assert f"target IoU {e2['target_iou']:.3f} against {e['target_iou']:.3f}" in doc
    assert f"head AUC {side['metrics']['head_auc']:.3f} against {m['head_auc']:.3f}" in doc
    _, vs75 = screen_rows({"AE1 of every size, 75 epochs": (w / "sweep-val-75", w / "adapt-val-75"),
                           "log": (w / "sweep-val-log", w / "adapt-val-log")}, "AE1 of every size, 75 epochs")
    cells = next(r for r in vs75 if r.startswith("| log | all |")).split(" | ")
    assert f"(re-adaptation {cells[2]}, first task {cells[3].rstrip(' |')})" in doc.replace("\n  ", " ")


def _doc_commands(path: Path) -> list[str]:
    """The `grammargrasp ...` commands in the shell code blocks of a Markdown file, continuation lines joined."""
    found, inside, lang, block = [], False, "", []
    for line in path.read_text().splitlines():
        if line.startswith("```"):
            if inside and lang in ("", "bash", "sh"):
                for joined in re.sub(r"\\\n\s*", " ", "\n".join(block)).splitlines():
                    found += [c.strip() for c in re.findall(r"grammargrasp [^#;&|]*", joined)]
            inside, lang, block = not inside, line[3:].strip(), []
        elif inside:
            block.append(line)
    return found


def test_every_doc_command_that_loads_weights_names_them():
    """A command in docs/ that explores with AE3 weights (explore, sweep, adapt, the benches that load them)
    names `--weights`, so that it reruns with the weights its figures came from after the default changes
    (it changed on 2026-12-22 and 2026-12-24); `--report` and `--compare` only read records."""
    uses = re.compile(r"grammargrasp (explore|sweep|adapt|bench (explore|experiments|penalty|basis))\b")
    commands = [(p.name, c) for p in sorted((ROOT / "docs").glob("*.md")) for c in _doc_commands(p)]
    loading = [(n, c) for n, c in commands if uses.match(c) and not re.search(r"--report|--compare", c)]
    assert len(loading) > 40  # the parser finds the docs' commands
    unnamed = [f"{n}: {c[:100]}" for n, c in loading if "--weights" not in c]
    assert not unnamed, unnamed
    assert any("--weights every-size" in c for _, c in loading)


def test_the_readme_table_of_the_default_weights_comes_from_their_records():
    """README, the default weights beside the paper's Table I: every figure from the committed evaluations of
    `every-size` (AE2, AE3 and the head on the test split; its AE1 on both test sets)."""
    from grammargrasp import weights

    assert weights.DEFAULT == "every-size"
    data = ROOT / "docs" / "data"
    ae2, ae3, head = (json.loads((data / "eval-every-size" / f"{m}_test.json").read_text())
                      for m in ("ae2", "ae3", "head"))
    own, fn = (json.loads((data / "ae1-wide" / "wide-log-50" / f"{s}.json").read_text())
               for s in ("targets16", "fn100"))
    readme = (ROOT / "README.md").read_text()
    table = readme[readme.index("The default weights (`every-size`) on held-out test parts"):]
    table = table[:table.index("\n\n", table.index("| model |"))]
    rows = {r.split(" | ")[0].strip("| "): r for r in table.splitlines() if r.startswith("| A")}
    assert f"| {own['accuracy']:.2%} | {own['iou']:.3f} |".replace("%", " %") in rows["AE1 (target), default parts"]
    assert (f"| {fn['accuracy']:.2%} | {fn['iou']:.3f} (box fill {fn['bbox_fill_iou']:.3f}; feature IoU "
            f"{fn['feature_iou']:.3f}) |").replace("%", " %") in rows["AE1 (target), FeatureNet-style 100 mm"]
    assert f"mass {fn['mass_rel_error']:.1%}".replace("%", " %") in rows["AE1 (target), FeatureNet-style 100 mm"]
    assert (f"| {ae2['accuracy']:.2%} | {ae2['iou']:.3f} | {ae2['pose_error_mm']:.2f} mm, "
            f"{ae2['pose_error_deg']:.2f} deg "
            f"(successful grasps: {head['ae2_pose_mm']:.2f} mm, {head['ae2_pose_deg']:.2f} deg) |"
            ).replace("%", " %") in rows["AE2 (fingertip + pose)"]
    assert (f"| {ae3['latent_accuracy']:.1%} (latent) | {ae3['target_iou']:.3f} (target, end to end) | "
            f"{ae3['pose_error_mm']:.2f} mm, {ae3['pose_error_deg']:.1f} deg (successful grasps: "
            f"{head['ae3_pose_mm']:.2f} mm, {head['ae3_pose_deg']:.1f} deg) |"
            ).replace("%", " %") in rows["AE3 (fusion)"]


def test_the_readme_quick_table_is_the_quick_reports():
    """README's Table I of `reproduce --scale quick` copies docs/reproduce-quick.md's, row by row (it had gone
    stale once: a rerun changed the report and not the README)."""
    report = (ROOT / "docs" / "reproduce-quick.md").read_text()
    readme = (ROOT / "README.md").read_text()
    quick = readme[readme.index("`docs/reproduce-quick.md` is the report of"):
                   readme.index("The paper-size figures follow")]
    theirs = {r.split(" | ")[0].strip("| "): r.split(" | ") for r in report.splitlines() if r.startswith("| AE")
              or r.startswith("| RL agent")}
    ours = {r.split(" | ")[0].strip("| "): r for r in quick.splitlines()
            if r.startswith("| AE") or r.startswith("| RL")}
    assert set(ours) == {"AE1", "AE2", "AE3", "RL agent"} <= set(theirs)
    for model in ("AE1", "AE2", "AE3"):
        accuracy, errors = theirs[model][2], theirs[model][3]
        assert f"| {accuracy.replace('%', ' %')} |" in ours[model], model
        assert errors.replace("end-to-end ", "") in ours[model].replace("end-to-end ", ""), model
    value, low, high = re.findall(r"-?\d+\.\d", theirs["RL agent"][2])
    assert f"{value} % (95 % CI {low} % to +{high} %)" in ours["RL agent"]


def test_the_pose_rows_screen_comes_from_the_committed_runs():
    """docs/autoencoders.md, "AE2's round trip kept": the validation rows rebuilt from the committed runs, the
    recipe-alone row is the shipped `every-size` bit for bit, each variant differs from it in the flags its row
    names, the sidecar's round trip equals `evaluate ae2`'s, the held-out figures come from the test-split JSON
    of the committed weights; docs/grasp-aware.md's agent screen is rebuilt against `every-size`'s records."""
    import dataclasses

    from grammargrasp.report import ablation_table
    from grammargrasp.train import AE3Config

    folder = ROOT / "docs" / "data" / "ablation-pose-rows"
    doc = (ROOT / "docs" / "autoencoders.md").read_text()
    assert ablation_table(folder, "ae3-pose") in doc
    shipped = json.loads((ROOT / "src" / "grammargrasp" / "weights" / "ae3-every-size.json").read_text())
    assert json.loads((folder / "every-size" / "ae3.json").read_text())["weights_sha256"] == shipped["weights_sha256"]
    base = json.loads((folder / "every-size" / "config.json").read_text())
    base_ae1 = json.loads((folder / "every-size" / "ae3.json").read_text())["ae1_sha256"]
    manifest = json.loads((folder / "manifest.json").read_text())
    for v in manifest["variants"]:
        cfg = json.loads((folder / v["name"] / "config.json").read_text())
        side = json.loads((folder / v["name"] / "ae3.json").read_text())
        ev = json.loads((folder / v["name"] / "eval.json").read_text())
        assert ev["split"] == "val" and ev["n_samples"] == 7000
        assert side["metrics"]["random_pose_error_deg"] == pytest.approx(ev["pose_error_deg"], rel=1e-5)
        default = {f.name: f.default for f in dataclasses.fields(AE3Config)}  # a key older runs did not write
        changed = {k for k in cfg if cfg.get(k, default.get(k)) != base.get(k, default.get(k))} - {"out", "threads",
                                                                                                    "ae1"}
        assert side["ae1_sha256"] == base_ae1  # the same AE1 file by content: its path was resolved per copy
        flags = {"--pose-rows": "pose_rows", "--pose-path-weight": "pose_path_weight", "--tune-pose": "tune_pose",
                 "--pose-rows-weight": "pose_rows_weight", "--pose-steps": "pose_steps",
                 "--fusion-hidden": "hidden", "--pose-hidden": "pose_hidden"}
        named = {flags[f] for f in v["flags"].split() if f.startswith("--")}
        if cfg["tune_pose"] == "none":  # untuned: the round trip's weight is not used (the default 1 is recorded)
            changed -= {"pose_path_weight"}
        assert changed <= named | {"tune_pose"}, (v["name"], changed)
        assert ("--tune-pose" in v["flags"]) == (cfg["tune_pose"] != "none")
    w30 = folder / "rows-256-w30"
    side = json.loads((w30 / "ae3.json").read_text())
    assert side["weights_sha256"] == _sha256(w30 / "ae3.safetensors")
    assert (side["training"]["pose_rows"], side["training"]["pose_path_weight"]) == (256, 30.0)
    t, h = (json.loads((folder / "test-rows-256-w30" / f).read_text()) for f in ("ae2_test.json", "head_test.json"))
    assert t["split"] == "test" and h["split"] == "test" and t["pose_error_deg"] < 3.0 and t["pose_error_mm"] < 3.0
    flat = doc.replace("\n  ", " ")
    assert f"**{t['pose_error_mm']:.2f} mm and {t['pose_error_deg']:.2f} deg**" in flat
    assert f"test AUC {h['head_auc']:.3f} against the raw-pose classifier's {h['raw_pose_auc']:.3f}" in flat
    assert f"within {h['ae3_pose_mm']:.2f} mm and {h['ae3_pose_deg']:.1f} deg" in flat
    w = ROOT / "docs" / "data" / "ae1-wide"
    kept = "`--pose-rows 256 --pose-path-weight 30`"
    assert_screen_in_doc({"every-size": (w / "sweep-val-log", w / "adapt-val-log"),
                          kept: (folder / "sweep-val-w30", folder / "adapt-val-w30")}, "every-size")
    for steps in ("10000", "30000"):  # the longer refits, each against every-size alone
        run = f"w30-ps{steps[:2]}k"
        assert_screen_in_doc({"every-size": (w / "sweep-val-log", w / "adapt-val-log"),
                              f"`--pose-rows 256 --pose-path-weight 30 --pose-steps {steps}`":
                              (folder / f"sweep-val-{run}", folder / f"adapt-val-{run}")}, "every-size")
    for seed in (0, 1):  # the same validation tasks as every-size's screen
        pairs = [json.loads((d / f"seed{seed}" / "pairs.json").read_text())["pairs"]
                 for d in (w / "adapt-val-log", folder / "adapt-val-w30", folder / "adapt-val-w30-ps10k",
                           folder / "adapt-val-w30-ps30k")]
        assert all(p == pairs[0] for p in pairs)
    cand = folder / "rows-256-w30-steps-10k"
    side = json.loads((cand / "ae3.json").read_text())
    assert side["weights_sha256"] == _sha256(cand / "ae3.safetensors") and side["pose_path_steps"] == 10000
    t, h = (json.loads((folder / "test-rows-256-w30-steps-10k" / f).read_text())
            for f in ("ae2_test.json", "head_test.json"))
    assert t["split"] == h["split"] == "test" and t["pose_error_deg"] < 3.0
    assert f"**{t['pose_error_mm']:.2f} mm and {t['pose_error_deg']:.2f} deg**" in flat
    assert f"test AUC {h['head_auc']:.3f} against the raw-pose classifier's {h['raw_pose_auc']:.3f}" in flat
    readme = " ".join((ROOT / "README.md").read_text().split())
    es_head = json.loads((ROOT / "docs" / "data" / "eval-every-size" / "head_test.json").read_text())
    assert f"{t['pose_error_mm']:.2f} mm, {t['pose_error_deg']:.2f} deg" in readme
    assert f"test AUC {h['head_auc']:.3f} against `every-size`'s {es_head['head_auc']:.3f}" in readme


def test_the_linear_code_table_comes_from_the_committed_evaluations():
    """docs/autoencoders.md, "What holds AE3's latent accuracy": the validation table rebuilt from the records;
    each trained row's config differs from the shipped recipe it names in its flags only; the fidelity record's
    weights are the ones scored, and its held-out figures (test split, default and FeatureNet-style parts) come
    from its test JSON, beside AE1's own IoU on the same parts."""
    from grammargrasp.report import linear_bound_table

    folder = ROOT / "docs" / "data" / "ae3-linear"
    doc = (ROOT / "docs" / "autoencoders.md").read_text()
    assert linear_bound_table(folder) in doc
    manifest = json.loads((folder / "manifest.json").read_text())
    for r in manifest["rows"]:
        ev = json.loads((folder / r["name"] / "val.json").read_text())
        assert ev["split"] == "val" and ev["n_pairs"] == 14018 and ev["linear_fit_pairs"] == 20000
        if (folder / r["name"] / "config.json").exists():
            cfg = json.loads((folder / r["name"] / "config.json").read_text())
            side = json.loads((folder / r["name"] / "ae3.json").read_text())
            assert (cfg["latent"] or 32, side["architecture"]["ae3"]["latent"]) == (r["width"], r["width"])
            assert side["architecture"]["ae3"].get("skip", False) == ("--fusion-skip" in r["label"])
            assert bool(cfg["grasps"]) == r["name"].startswith("grasp-")
    skip = folder / "random-64-skip"
    side = json.loads((skip / "ae3.json").read_text())
    assert side["weights_sha256"] == _sha256(skip / "ae3.safetensors") and side["training"]["skip"]
    t, f = (json.loads((skip / n).read_text()) for n in ("test.json", "test-fn100.json"))
    own, fn = (json.loads((ROOT / "docs" / "data" / "ae1-wide" / "wide-log-50" / f"{s}.json").read_text())
               for s in ("targets16", "fn100"))
    assert t["split"] == f["split"] == "test" and t["latent_accuracy"] >= 0.95 and f["latent_accuracy"] >= 0.95
    assert max(t["pose_error_mm"], f["pose_error_mm"]) <= 5 and max(t["pose_error_deg"], f["pose_error_deg"]) <= 5
    assert f["target_iou"] >= 0.85 and abs(t["target_iou"] - own["iou"]) < 0.001  # AE3 keeps what AE1 brings
    flat = " ".join(doc.split())
    assert f"latent accuracy is **{t['latent_accuracy']:.3f}**" in flat
    assert f"within **{t['pose_error_mm']:.2f} mm and {t['pose_error_deg']:.2f} deg**" in flat
    assert f"IoU {t['target_iou']:.4f}" in flat and f"AE1 alone scores {own['iou']:.4f}" in flat
    assert (f"latent accuracy **{f['latent_accuracy']:.3f}**, target IoU **{f['target_iou']:.3f}** "
            f"(AE1 alone {fn['iou']:.3f})") in flat
    assert f"pose **{f['pose_error_mm']:.2f} mm and {f['pose_error_deg']:.2f} deg**" in flat
    readme = " ".join((ROOT / "README.md").read_text().split())
    assert (f"latent accuracy {100 * t['latent_accuracy']:.1f} %, pose {t['pose_error_mm']:.2f} mm and "
            f"{t['pose_error_deg']:.2f} deg, target IoU {t['target_iou']:.4f} end to end. AE1 alone scores "
            f"{own['iou']:.4f}") in readme
    assert (f"{100 * f['latent_accuracy']:.1f} %, IoU {f['target_iou']:.3f}, {f['pose_error_mm']:.2f} mm and "
            f"{f['pose_error_deg']:.2f} deg") in readme


def test_the_linear_path_agent_screen_comes_from_the_committed_records():
    """docs/grasp-aware.md, "A linear path and a 64-number z_C": the validation sweep and both adapt sets against
    `every-size`'s committed ones, on the same tasks."""
    w, a = ROOT / "docs" / "data" / "ae1-wide", ROOT / "docs" / "data" / "ae3-linear"
    assert_screen_in_doc({"every-size": (w / "sweep-val-log", w / "adapt-val-log"),
                          "`--fusion-skip --latent 64 --target-rows 256`": (a / "sweep-val-skip64r",
                                                                            a / "adapt-val-skip64r")}, "every-size")
    for seed in (0, 1):
        pairs = [json.loads((d / f"seed{seed}" / "pairs.json").read_text())["pairs"]
                 for d in (w / "adapt-val-log", a / "adapt-val-skip64r")]
        assert pairs[0] == pairs[1]
    side = json.loads((a / "grasp-skip-64-rows" / "ae3.json").read_text())
    assert side["architecture"]["ae3"]["skip"] and side["architecture"]["ae3"]["latent"] == 64
    doc = " ".join((ROOT / "docs" / "grasp-aware.md").read_text().split())
    m = side["metrics"]
    assert f"within {m['pose_error_mm']:.2f} mm and {m['pose_error_deg']:.1f} deg" in doc
    assert f"head AUC of {m['head_auc']:.3f}" in doc


def test_the_pose_rows_candidate_held_out_run_comes_from_the_committed_records():
    """docs/grasp-aware.md, the held-out run of `--pose-steps 10000`: its rows from the records merged with
    `every-size`'s and the pose agents'; the same test pairs as `every-size`'s; it does not beat `pose-reanchored`
    with an interval above 0, where `every-size` does, which is why the default stays."""
    import re

    data = ROOT / "docs" / "data"
    folders, tags = ("adapt-candidate-ps10k", "adapt-every-size-log", "adapt-tuned-pose"), ("ps", "log", "-")
    bases = ("pose", "pose-reanchored", "latent-aligned-reopen@log")
    low = _held_out_rows_in_doc(folders, bases, 1600, "latent-aligned-reopen@ps",
                                ("latent-aligned-reopen@ps", "latent-aligned-reopen@log"), 6 + 9, tags=tags)
    assert low("pose-reanchored", "all") < 0 < low("pose", "all")
    table, doc = _held_out_table(folders, bases, 1600, tags)
    line = next(x for x in table.splitlines() if x.startswith("| latent-aligned-reopen@log vs pose-reanchored | all |"))
    value, lo, hi = re.findall(r"-?\d+\.\d+", line.split("|")[3])
    assert float(lo) > 0 and f"`every-size` is +{value} % [+{lo}, +{hi}] in the same report" in doc
    pairs = [json.loads((data / f / "pairs.json").read_text()) for f in folders[:2]]
    assert pairs[0]["pairs"] == pairs[1]["pairs"] and pairs[0]["pools"] == pairs[1]["pools"]
    assert pairs[0]["settings"]["weights"] == _sha256(data / "ablation-pose-rows" / "rows-256-w30-steps-10k"
                                                      / "ae3.safetensors")


def test_the_24k_class_ceiling_comes_from_its_committed_records():
    """docs/autoencoders.md, the class ceiling at 24,000 FeatureNet-style parts at 32^3: the figures are the
    committed evaluation's, of the best epoch the sidecar names, on the test split of a 32^3 set."""
    d = ROOT / "docs" / "data" / "class-ceiling-24k" / "fn100-24k-32"
    ev, side, cfg = (json.loads((d / f).read_text()) for f in ("eval.json", "ae1.json", "config.json"))
    log = (d / "log.csv").read_text().splitlines()[1:]
    assert ev["split"] == "test" and cfg["class_only"] and side["architecture"]["grid_n"] == 32
    assert side["epoch"] == 10 and len(log) == 13
    assert min(range(len(log)), key=lambda i: float(log[i].split(",")[2])) + 1 == side["epoch"]
    doc = " ".join((ROOT / "docs" / "autoencoders.md").read_text().split())
    head, probe = 100 * ev["class_head_accuracy"], 100 * ev["probe_class_accuracy"]
    assert f"the ceiling is {head:.1f} %** (probe {probe:.1f} %" in doc
    assert f"constant guess {100 * ev['probe_constant_accuracy']:.1f} %), on {ev['n_samples']:,} held-out" in doc
    assert f"(probe {100 * ev['probe_train_accuracy']:.1f} % on its training latents)" in doc
    minutes = sum(float(r.split(",")[5]) for r in log) / 60
    assert f"{minutes:.0f} min at two threads" in doc


def test_the_symmetries_raise_the_class_ceiling_past_twice_the_parts():
    """docs/autoencoders.md, the class ceiling with `--augment symmetries`: the figures are the committed
    evaluation's; on the same 12,000 parts the turned samples beat the stored ones and the 24,000-part ceiling."""
    root = ROOT / "docs" / "data"
    d = root / "class-ceiling" / "fn100-12k-32-sym"
    ev, side, cfg = (json.loads((d / f).read_text()) for f in ("eval.json", "ae1.json", "config.json"))
    plain = json.loads((root / "class-ceiling" / "fn100-12k-32" / "eval.json").read_text())
    twice = json.loads((root / "class-ceiling-24k" / "fn100-24k-32" / "eval.json").read_text())
    assert cfg["augment"] == "symmetries" and cfg["class_only"] and cfg["data"] == "fn100-12k-32.h5"
    assert ev["split"] == "test" and ev["n_samples"] == plain["n_samples"] and side["architecture"]["grid_n"] == 32
    assert ev["class_head_accuracy"] > plain["class_head_accuracy"] + 0.1
    assert ev["class_head_accuracy"] > twice["class_head_accuracy"]
    assert ev["probe_train_accuracy"] - ev["probe_class_accuracy"] < 0.05  # it no longer overfits
    doc = " ".join((ROOT / "docs" / "autoencoders.md").read_text().split())
    assert (f"the classifier names **{100 * ev['class_head_accuracy']:.1f} %** of the held-out samples (probe "
            f"{100 * ev['probe_class_accuracy']:.1f} %), against {100 * plain['class_head_accuracy']:.1f} % without "
            f"it and {100 * twice['class_head_accuracy']:.1f} % on twice the parts") in doc
    assert f"its probe scores {100 * ev['probe_train_accuracy']:.1f} % on its training latents" in doc
    assert f"(without: {100 * plain['probe_train_accuracy']:.1f} %" in doc
    log = (d / "log.csv").read_text().splitlines()[1:]
    assert f"epoch {side['epoch']} of the {len(log)} allowed" in doc
    assert f"two threads, {sum(float(r.split(',')[5]) for r in log) / 60:.0f} min here" in doc
    readme = " ".join((ROOT / "README.md").read_text().split())
    assert (f"it lifts the classifier from {100 * plain['class_head_accuracy']:.1f} % to "
            f"{100 * ev['class_head_accuracy']:.1f} %") in readme
    by = ev["class_head_accuracy_by_class"]
    for name in ("blind_hole", "circular_end_pocket", "six_sides_pocket", "through_hole", "rectangular_passage"):
        assert f"{name} {by[name]:.2f}" in doc, name


def test_the_interim_augmented_ae1_on_24k_parts_comes_from_its_committed_records():
    """docs/autoencoders.md, AE1 with the class term and the symmetries on 24,000 parts at 32^3: the table is
    rebuilt from the records, the text quotes the committed evaluation of the epoch the sidecar names (the best
    of those run), every earlier scoring beside it, the goals it meets and misses, and the validation losses it
    lists are the log's."""
    from grammargrasp.report import ablation_table

    folder = ROOT / "docs" / "data" / "ablation-ae1-fn100-24k-32-sym"
    d = folder / "strided-fw4-cls1-32-sym"
    ev, side, cfg = (json.loads((d / f).read_text()) for f in ("eval.json", "ae1.json", "config.json"))
    assert cfg["augment"] == "symmetries" and cfg["class_weight"] == 1 and cfg["data"] == "fn100-24k-32.h5"
    assert ev["split"] == "test" and side["architecture"]["grid_n"] == 32 and "iou" in ev
    log = [r.split(",") for r in (d / "log.csv").read_text().splitlines()[1:]]
    losses = [float(r[2]) for r in log]
    best, run = side["epoch"], len(log)
    assert losses.index(min(losses)) + 1 == best
    earlier = {int(p.stem.removeprefix("eval-epoch")): json.loads(p.read_text()) for p in d.glob("eval-epoch*.json")}
    earlier = dict(sorted(earlier.items()))
    assert len(earlier) >= 4 and max(earlier) < best
    doc = (ROOT / "docs" / "autoencoders.md").read_text()
    assert ablation_table(folder, "ae1") in doc
    flat = " ".join(doc.split())
    assert "its validation loss: " + ", ".join(f"{v:.2f}" for v in losses) + " (" in flat
    first = min(earlier)
    assert (f"**After {best} epochs (the best of {run}) the probe reads {100 * ev['probe_class_accuracy']:.1f} %** "
            f"of the {ev['n_samples']:,} held-out samples (its own head {100 * ev['class_head_accuracy']:.1f} %; "
            + ", ".join(f"after {n} {'epochs ' if n == first else ''}{100 * e['probe_class_accuracy']:.1f} %"
                        for n, e in earlier.items()) + ")") in flat
    weakest = sorted(ev["class_head_accuracy_by_class"].items(), key=lambda kv: kv[1])[:4]
    assert "Weakest classes: " + ", ".join(f"{c} {a:.2f}" for c, a in weakest[:3]) in flat
    assert f"and {weakest[3][0]} {weakest[3][1]:.2f}" in flat
    assert f"the probe scores {100 * ev['probe_train_accuracy']:.1f} % on the training latents" in flat
    assert (f"IoU {ev['iou']:.3f}, {ev['iou_above_bbox_fill']:.3f} above the box fill, feature IoU "
            f"{ev['feature_iou']:.3f}, mass {100 * ev['mass_rel_error']:.1f} %, "
            f"COM {ev['com_error_mm']:.2f} mm (" + "; ".join(
                f"after {n} {'epochs ' if n == first else ''}{e['iou']:.3f}, +{e['iou_above_bbox_fill']:.3f}, "
                f"{e['feature_iou']:.3f}, {100 * e['mass_rel_error']:.1f} %, {e['com_error_mm']:.2f} mm"
                for n, e in earlier.items()) + ")") in flat
    assert earlier[13]["iou_above_bbox_fill"] < 0.08 <= earlier[15]["iou_above_bbox_fill"]  # crossed between them
    scores = [*earlier.values(), ev]
    probes = [e["probe_class_accuracy"] for e in scores]
    assert probes == sorted(probes), "the text says the probe rose at every scoring"
    # The goals: the four the records meet are named with the box-fill margin, the rest with their shortfall.
    assert ev["iou"] >= 0.9 and ev["mass_rel_error"] <= 0.03 and ev["com_error_mm"] <= 2
    assert f"the box-fill margin at {ev['iou_above_bbox_fill']:.4f}" in flat and ev["iou_above_bbox_fill"] >= 0.08
    probe_met, feature_met = ev["probe_class_accuracy"] >= 0.9, ev["feature_iou"] >= 0.7
    if not probe_met and not feature_met:
        short = 100 * (0.9 - ev["probe_class_accuracy"])
        assert (f"the probe's 90 % and the feature IoU's 0.70 are not yet, {short:.1f} points and "
                f"{0.7 - ev['feature_iou']:.3f} short") in flat
    elif probe_met and not feature_met:
        assert (f"the probe at {100 * ev['probe_class_accuracy']:.1f} %); the feature IoU's 0.70 is not, "
                f"{0.7 - ev['feature_iou']:.3f} short") in flat
    elif feature_met and not probe_met:
        assert (f"COM, the feature IoU at {ev['feature_iou']:.3f}); the probe's 90 % is not, "
                f"{100 * (0.9 - ev['probe_class_accuracy']):.1f} points short") in flat
    else:
        assert "All six of issue 10's AE1 goals are met here" in flat
    # The trend since epoch 21: what the probe gained an epoch, and the feature IoU at each scoring.
    late = {n: e for n, e in [*earlier.items(), (best, ev)] if n >= 21}
    f_iou = [e["feature_iou"] for e in late.values()]
    gain = 100 * (ev["probe_class_accuracy"] - late[21]["probe_class_accuracy"])
    assert (f"- From epoch 21 to {best} the validation loss fell {losses[20] - losses[best - 1]:.3f} and the probe "
            f"rose {gain:.1f} points ({gain / (best - 21):.2f} an epoch), while at the {len(late)} scorings of those "
            f"epochs the feature IoU read {', '.join(f'{v:.3f}' for v in f_iou[:-1])} and {f_iou[-1]:.3f}") in flat
    before = json.loads((ROOT / "docs" / "data" / "ablation-ae1-fn100-32" / "strided-fw4-cls1-32" / "eval.json")
                        .read_text())
    assert ev["probe_class_accuracy"] > before["probe_class_accuracy"]
    assert f"above the {100 * before['probe_class_accuracy']:.1f} % of the 12-epoch AE1" in flat
    assert f"(epoch 12 alone on the cores: {float(log[11][-2]) / 60:.1f} min)" in flat


def test_the_cosine_tail_of_the_24k_ae1_comes_from_its_committed_records():
    """docs/autoencoders.md, "A cosine tail from epoch 29": the tail started at the committed epoch-29 weights
    (the SHA-256 its sidecar records), ran its schedule to the end, and the text quotes its log and scores, the
    change from epoch 29 and which of issue 10's AE1 goals it meets; the shipped weights are the sidecar's."""
    import hashlib

    folder = ROOT / "docs" / "data" / "ablation-ae1-fn100-24k-32-sym"
    base, tail = folder / "strided-fw4-cls1-32-sym", folder / "strided-fw4-cls1-32-sym-tail"
    ev, side, cfg, train = (json.loads((tail / f).read_text()) for f in ("eval.json", "ae1.json", "config.json",
                                                                         "train.json"))
    ev0, side0 = (json.loads((base / f).read_text()) for f in ("eval.json", "ae1.json"))
    assert side0["epoch"] == 29 and side["init_from"]["epoch"] == 29
    assert side["init_from"]["weights_sha256"] == side0["weights_sha256"]
    assert hashlib.sha256((tail / "ae1.safetensors").read_bytes()).hexdigest() == side["weights_sha256"]
    assert (cfg["lr_schedule"], cfg["lr"], cfg["epochs"]) == ("cosine", 0.001, train["epochs_run"])
    for key in ("augment", "class_weight", "feature_weight", "downsample", "data", "seed", "split_seed"):
        assert cfg[key] == json.loads((base / "config.json").read_text())[key], key
    log = [r.split(",") for r in (tail / "log.csv").read_text().splitlines()[1:]]
    losses = [float(r[2]) for r in log]
    assert len(log) == train["epochs_run"] and losses.index(min(losses)) + 1 == side["epoch"] == train["best_epoch"]
    flat = " ".join((ROOT / "docs" / "autoencoders.md").read_text().split())
    assert (f"its validation loss: {', '.join(f'{v:.3f}' for v in losses)} (epoch 29's: "
            f"{side0['val_loss']:.3f})") in flat
    secs = [float(r[-2]) for r in log]
    assert (f"in {sum(secs) / 60:.1f} min at two threads ({min(secs) / 60:.1f}-{max(secs) / 60:.1f} min an "
            "epoch)") in flat
    pts = 100 * (ev["probe_class_accuracy"] - ev0["probe_class_accuracy"])
    assert (f"**After the tail's epoch {side['epoch']} the probe reads {100 * ev['probe_class_accuracy']:.1f} %** "
            f"({pts:+.1f} points on epoch 29; its own head {100 * ev['class_head_accuracy']:.1f} %), IoU "
            f"{ev['iou']:.3f}, {ev['iou_above_bbox_fill']:.3f} above the box fill, feature IoU {ev['feature_iou']:.3f} "
            f"({ev['feature_iou'] - ev0['feature_iou']:+.3f}), mass {100 * ev['mass_rel_error']:.1f} %, COM "
            f"{ev['com_error_mm']:.2f} mm") in flat
    met = {"IoU": ev["iou"] >= 0.9, "the box-fill margin": ev["iou_above_bbox_fill"] >= 0.08,
           "the feature IoU": ev["feature_iou"] >= 0.7, "the probe": ev["probe_class_accuracy"] >= 0.9,
           "mass": ev["mass_rel_error"] <= 0.03, "COM": ev["com_error_mm"] <= 2.0}
    named = ", ".join(k for k, ok in met.items() if ok)
    words = {6: "All", 5: "Five", 4: "Four", 3: "Three"}
    assert f"{words[sum(met.values())]} of issue 10's six AE1 goals are met by the tail ({named})" in flat
    readme = (ROOT / "README.md").read_text()
    row = next(r for r in readme.splitlines() if r.startswith("| AE1 (target), FeatureNet-style 100 mm at 32^3"))
    assert (f"| 90.52% | {ev['accuracy']:.2%} | {ev['iou']:.3f} (box fill {ev['bbox_fill_iou']:.3f}; feature IoU "
            f"{ev['feature_iou']:.3f}; probe {ev['probe_class_accuracy']:.1%}) |").replace("%", " %") in row
    assert f"mass {ev['mass_rel_error']:.1%}, COM {ev['com_error_mm']:.2f} mm".replace("%", " %") in row
    assert ("all six AE1 goals met" in row) == all(met.values())
    flat_readme = " ".join(readme.split())
    assert "docs/data/ablation-ae1-fn100-24k-32-sym/strided-fw4-cls1-32-sym-tail" in flat_readme
    assert (f"on 24,000 such parts ({side0['epoch']} epochs at a constant rate, then a {len(log)}-epoch cosine tail "
            f"through `--init-from`) reads the class linearly from z_T on {100 * ev['probe_class_accuracy']:.1f} % of "
            f"held-out samples (goal 90 %) at IoU {ev['iou']:.3f}, {ev['iou_above_bbox_fill']:.3f} above the box "
            f"fill, feature IoU {ev['feature_iou']:.3f}, mass error {100 * ev['mass_rel_error']:.1f} % and COM error "
            f"{ev['com_error_mm']:.2f} mm") in flat_readme


def test_the_allocator_table_comes_from_the_committed_benchmarks():
    """docs/benchmarks.md, "The allocator": each row from the two JSONs `bench train` wrote, one per setting."""
    folder = ROOT / "docs" / "data" / "bench-train-allocator"
    doc = (ROOT / "docs" / "benchmarks.md").read_text()
    for grid in (16, 32):
        runs = {s: json.loads((folder / f"bench-train-{grid}-{s}.json").read_text()) for s in ("system", "keep")}
        for setting, r in runs.items():
            assert {r["ae1_allocator"], r["ae2_allocator"]} == {setting} and r["ae1_grid_n"] == grid
        for kind in ("ae1", "ae2"):
            cells = []
            for setting in ("system", "keep"):
                r = runs[setting]
                cells += [f"{r[f'{kind}_loop_samples_per_s']:.1f}", f"{r[f'{kind}_loop_minor_faults_per_sample']:.1f}",
                          f"{100 * r[f'{kind}_loop_system_time_share']:.1f} %"]
            speedup = runs["keep"][f"{kind}_loop_samples_per_s"] / runs["system"][f"{kind}_loop_samples_per_s"]
            row = f"| {grid}^3 | {kind.upper()} | " + " | ".join(cells) + f" | {speedup:.2f} |"
            assert row in doc, row
            assert runs["keep"][f"{kind}_loop_minor_faults_per_sample"] < 1 < speedup


def test_the_equal_episodes_both_starts_comparison_comes_from_the_committed_records(tmp_path):
    """docs/design.md, "At equal episodes, from both starts": 320 candidates, the explorer set out from the proposal
    and from the best family's encoding; the records rebuild compare.md and the doc's row, and the part-by-part
    claims against the best family and against the two one-start searches hold."""
    from grammargrasp.design.compare import read_records, report

    data = ROOT / "docs" / "data" / "design-compare-val-equal-both"
    records = read_records(data / "records.jsonl")
    assert len(records) == 8 and all(r["settings"]["design"]["starts"] == "both" for r in records)
    assert {r["design"]["candidates"] for r in records} == {320}
    assert all(r["design"]["start"].startswith("proposal+") for r in records)
    report(records, tmp_path)
    md = (tmp_path / "compare.md").read_text()
    assert md == (data / "compare.md").read_text()
    assert md.splitlines()[2] in (ROOT / "docs" / "design.md").read_text()
    proposal = {r["sample"]: r for r in read_records(ROOT / "docs" / "data" / "design-compare-val-equal"
                                                     / "records.jsonl")}
    families = {r["sample"]: r for r in read_records(ROOT / "docs" / "data" / "design-compare-val-equal-families"
                                                     / "records.jsonl")}
    best = [r["families"][r["best_family"]]["objective"] for r in records]
    mine = [r["design"]["objective"] for r in records]
    pairs = list(zip(mine, best, strict=True))
    assert sum(m > b for m, b in pairs) == 6 and sum(m == b for m, b in pairs) == 1
    assert all(r["best_family"] == proposal[r["sample"]]["best_family"] for r in records)
    delta = [r["design"]["objective"] - proposal[r["sample"]]["design"]["objective"] for r in records]
    assert sum(d > 0 for d in delta) == 5 and sum(d < 0 for d in delta) == 3 and min(delta) > -0.010
    blind = next(r for r in records if r["class"] == "blind_hole")
    assert families[blind["sample"]]["design"]["objective"] == 1.0 and blind["design"]["objective"] > 1.14


def test_the_test_split_comparison_from_both_starts_comes_from_the_committed_records(tmp_path):
    """docs/design.md, "The test-split comparison at equal episodes, from both starts": the records rebuild
    compare.md and the doc's row, and the part-by-part claims against the best family and the proposal's own
    320-candidate search hold."""
    import collections

    from grammargrasp.design.compare import read_records, report

    data = ROOT / "docs" / "data" / "design-compare-test-equal-both"
    records = read_records(data / "records.jsonl")
    assert len(records) == 24 and all(r["settings"]["design"]["starts"] == "both" for r in records)
    assert {r["design"]["candidates"] for r in records} == {320} and all(r["settings"]["split"] == "test"
                                                                          for r in records)
    report(records, tmp_path)
    md = (tmp_path / "compare.md").read_text()
    assert md == (data / "compare.md").read_text()
    doc = (ROOT / "docs" / "design.md").read_text()
    assert md.splitlines()[2] in doc
    best = {r["sample"]: r["families"][r["best_family"]]["objective"] for r in records}
    wins = [r for r in records if r["design"]["objective"] > best[r["sample"]]]
    losses = [r for r in records if r["design"]["objective"] < best[r["sample"]]]
    assert (len(wins), len(losses)) == (16, 7)
    assert collections.Counter(r["best_family"] for r in losses) == {"pins": 4, "concave_cylinder": 2,
                                                                     "convex_cylinder": 1}
    assert all(r["design"]["objective"] > 1 for r in records)
    proposal = {r["sample"]: r for r in read_records(ROOT / "docs" / "data" / "design-compare-test-equal"
                                                     / "records.jsonl")}
    delta = {r["class"]: r["design"]["objective"] - proposal[r["sample"]]["design"]["objective"] for r in records}
    assert (sum(d > 0 for d in delta.values()), sum(d < 0 for d in delta.values())) == (11, 10)
    assert min(delta, key=delta.get) == "circular_end_pocket" and -0.018 < min(delta.values()) < -0.017
    old_wins = sum(r["design"]["objective"] > r["families"][r["best_family"]]["objective"] for r in proposal.values())
    assert old_wins == 12


def test_the_48_part_test_split_comparison_from_both_starts_comes_from_the_committed_records(tmp_path):
    """docs/design.md, "The same comparison on 48 test parts": the 24-part run resumed with --parts 48; its first
    24 records are the 24-part run's, the records rebuild compare.md and the doc's row, and the text's counts
    (wins, ties, losses by family, the second half alone, the design's time) hold."""
    import collections

    from grammargrasp.design.compare import read_records, report

    data = ROOT / "docs" / "data" / "design-compare-test-equal-both48"
    records = read_records(data / "records.jsonl")
    first = (ROOT / "docs" / "data" / "design-compare-test-equal-both" / "records.jsonl").read_text()
    assert (data / "records.jsonl").read_text().startswith(first)
    assert len(records) == 48 and len({r["settings"]["split"] for r in records}) == 1
    assert all(r["settings"] == records[0]["settings"] for r in records) and records[0]["settings"]["split"] == "test"
    assert collections.Counter(r["class"] for r in records) == {c: 2 for c in {r["class"] for r in records}}
    report(records, tmp_path)
    md = (tmp_path / "compare.md").read_text()
    assert md == (data / "compare.md").read_text()
    doc = " ".join((ROOT / "docs" / "design.md").read_text().split())
    assert md.splitlines()[2] in doc
    s = json.loads((tmp_path / "summary.json").read_text())["groups"]["all"]["beats_best_family"]
    assert s["ci95_low"] > 0.5 and s["value"] >= 0.6  # issue 12's share goal, interval included

    def outcome(rs):
        pairs = [(r["design"]["objective"], r["families"][r["best_family"]]["objective"]) for r in rs]
        return sum(m > b for m, b in pairs), sum(m == b for m, b in pairs), sum(m < b for m, b in pairs)

    assert outcome(records) == (32, 6, 10) and outcome(records[24:]) == (16, 5, 3)
    assert "on 32 of 48 parts: 66.7 %, 95 % interval 54.2-79.2 %" in doc
    losses = [r for r in records if r["design"]["objective"] < r["families"][r["best_family"]]["objective"]]
    assert collections.Counter(r["best_family"] for r in losses) == {"concave_cylinder": 5, "pins": 4,
                                                                     "convex_cylinder": 1}
    assert all(r["design"]["objective"] > 1 for r in records)
    half = report(records[24:], tmp_path / "half")["groups"]["all"]["beats_best_family"]
    assert f"16 of 24 (interval {100 * half['ci95_low']:.1f}-{100 * half['ci95_high']:.1f} %)" in doc
    times = [json.loads(line)["design_s"] for line in (data / "timings.jsonl").read_text().splitlines()[24:]]
    assert (f"**{sum(times) / len(times):.0f} s per part on average ({min(times):.0f}-{max(times):.0f} s)**"
            in doc)


def test_the_frozen_token_test_run_comes_from_its_records_and_meets_the_goals_it_was_run_for(tmp_path):
    """docs/design.md, "The frozen token on the same 48 test parts": the run is `masked`'s 48-part test run with
    `--weights masked-frozen` (same parts, order, settings and seed); its records rebuild compare.md and the
    doc's row, the goals' figures and the counts of the text hold, and the pairing with `masked`'s run
    rebuilds through the CLI."""
    import collections

    import numpy as np
    from conftest import run_cli

    from grammargrasp.design.compare import read_records, report

    data = ROOT / "docs" / "data"
    run, masked = data / "design-compare-test-frozen48", data / "design-compare-test-equal-both48"
    records, theirs = read_records(run / "records.jsonl"), read_records(masked / "records.jsonl")
    assert [r["sample"] for r in records] == [r["sample"] for r in theirs] and len(records) == 48
    assert all(r["settings"] == {**theirs[0]["settings"], "weights": "masked-frozen"} for r in records)
    s = report(records, tmp_path)["groups"]["all"]
    md = (tmp_path / "compare.md").read_text()
    assert md == (run / "compare.md").read_text()
    doc = " ".join((ROOT / "docs" / "design.md").read_text().split())
    assert md.splitlines()[2] in doc
    b, f = s["beats_best_family"], s["force_saving_vs_best_family"]
    assert b["value"] >= 0.6 and b["ci95_low"] > 0.5 and f["value"] >= 0.2  # issue 12's goals, as the doc says
    assert (f"on 32 of 48 parts: {100 * b['value']:.1f} %, 95 % interval {100 * b['ci95_low']:.1f}-"
            f"{100 * b['ci95_high']:.1f} %") in doc
    assert (f"{s['mean_force_design_N']:.2f} N against {s['mean_force_best_family_N']:.2f} N: {100 * f['value']:.1f} % "
            f"less (interval {100 * f['ci95_low']:.1f}-{100 * f['ci95_high']:.1f} %)") in doc

    def best(r):
        return r["families"][r["best_family"]]

    wins = [r["design"]["objective"] > best(r)["objective"] for r in records]
    losses = [r for r in records if r["design"]["objective"] < best(r)["objective"]]
    assert (sum(wins), sum(wins[:24]), sum(wins[24:]), len(losses)) == (32, 15, 17, 15)
    assert collections.Counter(r["best_family"] for r in losses) == {"concave_cylinder": 8, "pins": 5, "flat": 1,
                                                                     "dome": 1}
    dead = [r for r in records if r["design"]["objective"] <= 1]
    assert [(r["sample"], r["class"]) for r in dead] == [(864, "o_ring")]
    assert all(v["objective"] == 0 for v in (dead[0]["design"], dead[0]["random"], *dead[0]["families"].values()))
    assert next(r for r in theirs if r["sample"] == 864)["design"]["objective"] > 1
    dz = np.array([r["design"]["holding_force_N"] for r in records])
    fz = np.array([best(r)["holding_force_N"] for r in records])
    assert f"on 32 of the 48 parts (median ratio {np.median(dz / fz):.2f})" in doc and int((dz < fz).sum()) == 32
    t = [json.loads(line)["design_s"] for line in (run / "timings.jsonl").read_text().splitlines()]
    assert f"**{np.mean(t):.0f} s per part on average ({min(t):.0f}-{max(t):.0f} s)**" in doc
    # the rerun with the decays stopped early: the same parts, its times as the doc gives them
    rows = [json.loads(line) for line in (run / "timings-decays-stopped.jsonl").read_text().splitlines()]
    assert sorted(r["sample"] for r in rows) == sorted(r["sample"] for r in records)
    t2 = [r["design_s"] for r in rows]
    assert max(t2) < 120 and f"**{np.mean(t2):.1f} s per part on average ({min(t2):.1f}-{max(t2):.1f} s)**" in doc
    core = [sum(sum(v for k, v in r.items() if k.endswith("_s")) for r in rs) / 60 for rs in (
        rows, [json.loads(line) for line in (run / "timings.jsonl").read_text().splitlines()])]
    assert f"the whole run {core[0]:.1f} min of core time against {core[1]:.1f}" in doc
    proc = run_cli("design-compare", "--versus", str(masked / "records.jsonl"), str(run / "records.jsonl"),
                   "--out", str(tmp_path / "v"))
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "v" / "versus.md").read_text() == (run / "versus-masked" / "versus.md").read_text()
    v = json.loads((run / "versus-masked" / "versus.json").read_text())
    o, lf, fs = v["higher_objective"], v["lower_force"], v["force_saving_a_vs_b"]
    assert (f"`masked`'s design has the higher objective on {o['a']} parts, the frozen token's on {o['b']} "
            f"({o['equal']} equal; sign test p = {o['sign_test_p']:.2f}), and the lower worst force on {lf['a']} "
            f"against {lf['b']} (p = {lf['sign_test_p']:.2f})") in doc
    assert (f"`masked`'s mean worst force is {100 * fs['value']:.1f} % lower, with an interval of "
            f"{100 * fs['ci95_low']:.1f} % to {100 * fs['ci95_high']:.1f} %") in doc


def test_the_design_benchmark_table_comes_from_the_committed_jsons():
    """docs/benchmarks.md, "Fingertip design": each row from its `bench design` JSON; the default row is at
    `design`'s own defaults and weights; the goal is stated as the JSONs give it (every row but the full
    decays' under the issue's 2 minutes a part), the six runs of the slowest part, the ten runs before and after
    the decays were stopped early, and the scenes' speed-up from theirs."""
    import numpy as np

    from grammargrasp.registry import DESIGN_BUDGET, DESIGN_START, DESIGN_WEIGHTS

    doc = (ROOT / "docs" / "benchmarks.md").read_text()
    data = ROOT / "docs" / "data"
    rows = {"bench_design.json": f"320 candidates, both starts, `{DESIGN_WEIGHTS}` (default)",
            "bench_design-full-decays.json": f"320 candidates, both starts, `{DESIGN_WEIGHTS}`, full decays",
            "bench_design-masked.json": "320 candidates, both starts, `masked`",
            "bench_design-budget40.json": "40 candidates, proposal (earlier default)"}
    for name, label in rows.items():
        r = json.loads((data / name).read_text())
        times = ", ".join(f"{t:.1f}" for t in r["seconds_per_part"])
        row = (f"| {label} | {times} | **{r['mean_seconds_per_part']:.1f} / {r['max_seconds_per_part']:.1f}** | "
               f"{r['episodes_per_s']:.1f} |")
        assert row in doc, row
        assert r["mean_seconds_per_part"] < r["goal_seconds_per_part"] == 120
        assert (r["max_seconds_per_part"] < 120) == (name != "bench_design-full-decays.json")
    new = json.loads((data / "bench_design.json").read_text())
    assert (new["budget"], new["starts"]) == (DESIGN_BUDGET, DESIGN_START)
    assert f"--weights {DESIGN_WEIGHTS} " in new["command"]
    assert f"--budget {DESIGN_BUDGET} --starts {DESIGN_START}" in new["command"]
    full = json.loads((data / "bench_design-full-decays.json").read_text())
    assert full["command"] == new["command"]
    after = [full["seconds_per_part"][0]]
    for k in range(1, 7):
        (path,) = (data / "bench-design-144").glob(f"{k}-*.json")
        r = json.loads(path.read_text())
        weights = "masked" if "--weights masked " in r["command"] else "masked-frozen"
        code = "before (5d65384)" if path.stem.endswith("before") else "after"
        assert r["samples"] == [144] and f"| {k} | {code} | `{weights}` | {r['seconds_per_part'][0]:.1f} |" in doc
        if code == "after" and weights == "masked-frozen":
            after.append(r["seconds_per_part"][0])
    assert len(after) == 4 and f"the part took {min(after):.1f}-{max(after):.1f} s" in doc
    # the decays stopped early: every run of the table, the o_ring part's ranges and medians, the goal as they say
    part = {"full": [], "stopped": []}
    for k in range(1, 11):
        (path,) = [data / "bench_design.json"] if k == 9 else (data / "bench-design-decays").glob(f"{k}-*.json")
        r = json.loads(path.read_text())
        way = "full" if path.stem.endswith("full") else "stopped"
        assert r["command"].startswith(new["command"].split(" --parts")[0]) and r["samples"][0] == 144
        times = ", ".join(f"{t:.1f}" for t in r["seconds_per_part"])
        assert f"| {k} | {way} | {times} | {r['mean_seconds_per_part']:.1f} | {r['episodes_per_s']:.1f} |" in doc
        part[way].append(r["seconds_per_part"][0])
    flat = " ".join(doc.split())
    for way, times in part.items():
        assert f"{way} {min(times):.1f}-{max(times):.1f} s (median {np.median(times):.1f})" in flat
    cut = 1 - np.median(part["stopped"]) / np.median(part["full"])
    assert f"{100 * cut:.0f} % less at the median" in flat and max(part["stopped"]) < 120 < 140 < max(after)
    stopped = f"{min(part['stopped']):.1f}-{max(part['stopped']):.1f} s"
    assert (f"met in every run since the decays stop early, the slowest part at {stopped}; before that the slowest "
            f"part took {min(after):.1f}-{max(after):.1f} s") in flat
    sc = json.loads((data / "bench_scenes.json").read_text())
    assert f"**{sc['speedup']:.2f}x faster.**" in doc and sc["speedup"] > 1
    for way in ("each", "shared"):
        assert f"| {way} | " + ", ".join(f"{1e3 * t:.1f}" for t in sc["seconds_per_pad"][way]) in doc


def test_the_mask_from_variants_come_from_their_committed_records(tmp_path):
    """docs/design.md, "Keeping the unmasked AE3 exactly": the frozen variants' unmasked metrics are the
    checkpoint's (the same day's evaluate ae3 JSON, every figure equal), and the table's design figures are
    rebuilt from the validation records of each variant and of the shipped `masked` on the same parts."""
    from grammargrasp.design.compare import read_records, report

    d = ROOT / "docs" / "data" / "ae3-mask-from"
    base = json.loads((ROOT / "src" / "grammargrasp" / "weights" / "ae3.json").read_text())
    doc = " ".join((ROOT / "docs" / "design.md").read_text().split())
    for name in ("token", "encoder"):
        side = json.loads((d / name / "ae3.json").read_text())
        assert side["mask_from"]["weights_sha256"] == base["weights_sha256"]
        assert side["architecture"]["ae3"].get("mask_encoder", False) is (name == "encoder")  # token: made before
        for key in ("head_auc", "pose_error_mm", "pose_error_deg", "latent_mse"):
            # the checkpoint's own were computed on an earlier day's machine: equal to 6 digits
            assert side["metrics"][key] == pytest.approx(base["metrics"][key], rel=1e-5), (name, key)
    token = json.loads((d / "token" / "eval-val.json").read_text())
    same_day = json.loads((d / "grasp-aware-eval-val.json").read_text())
    assert token == same_day
    wide = json.loads((d / "wide-256" / "eval-val.json").read_text())
    shipped = json.loads((ROOT / "docs" / "data" / "ae3-masked-eval-val.json").read_text())
    assert wide["latent_accuracy"] < shipped["latent_accuracy"] < token["latent_accuracy"] - 0.02
    assert f"| {100 * token['latent_accuracy']:.1f} % (identical) |" in doc
    assert f"| {100 * wide['latent_accuracy']:.1f} % |" in doc

    def row(folder):
        records = read_records(folder / "records.jsonl")
        md = report(records, tmp_path / folder.name)
        assert (tmp_path / folder.name / "compare.md").read_text() == (folder / "compare.md").read_text()
        a = md["groups"]["all"]
        wins = sum(r["design"]["objective"] > r["families"][r["best_family"]]["objective"] for r in records)
        b = a["beats_best_family"]
        share = (f"{wins} of {len(records)}: {100 * b['value']:.1f} % [{100 * b['ci95_low']:.1f} %, "
                 f"{100 * b['ci95_high']:.1f} %]")
        return share, f"{a['mean_force_design_N']:.2f} / {a['mean_force_best_family_N']:.2f} N"

    whole = ROOT / "docs" / "data" / "design-compare-val-equal-both24"
    first = (ROOT / "docs" / "data" / "design-compare-val-equal-both" / "records.jsonl").read_text()
    assert (whole / "records.jsonl").read_text().startswith(first)
    share, force = row(whole)
    assert f"| **{share}** | **{force}** |" in doc
    for name in ("token", "encoder", "distil-1"):
        share, force = row(ROOT / "docs" / "data" / "design-compare-val-mask-from" / name)
        assert f"| {share} | {force} |" in doc, name
    held = json.loads((d / "distil-1" / "eval-val.json").read_text())
    for key, value in held.items():  # "every unmasked figure stays within 2 points"
        if isinstance(value, float) and ("accuracy" in key or "iou" in key):
            assert abs(value - same_day[key]) < 0.02, key
    assert f"| {100 * held['latent_accuracy']:.1f} % |" in doc
    assert json.loads((d / "distil-1" / "ae3.json").read_text())["mask_from"]["distil"] == 1.0
    tok = read_records(ROOT / "docs" / "data" / "design-compare-val-mask-from" / "token" / "records.jsonl")
    assert [r["sample"] for r in tok] == [r["sample"] for r in read_records(whole / "records.jsonl")]
    assert {r["settings"]["split"] for r in tok} == {"val"}


def test_the_48_part_validation_pairing_of_masked_and_token_comes_from_its_records(tmp_path):
    """docs/design.md, "48 validation parts": both runs extend the 24-part ones byte for byte, the pairing
    rebuilds from the two records files (through the CLI, as the doc's command does), and the doc's table and
    text quote it and the two summaries."""
    import numpy as np
    from conftest import run_cli

    from grammargrasp.design.compare import read_records, report

    data = ROOT / "docs" / "data"
    held = data / "design-compare-val-mask-from"
    runs = {"masked": data / "design-compare-val-equal-both48", "token": held / "token48"}
    before = {"masked": data / "design-compare-val-equal-both24", "token": held / "token"}
    doc = " ".join((ROOT / "docs" / "design.md").read_text().split())
    cells = {}
    for name, d in runs.items():
        text = (d / "records.jsonl").read_text()
        assert text.startswith((before[name] / "records.jsonl").read_text()) and len(text.splitlines()) == 48
        recs = read_records(d / "records.jsonl")
        assert {(r["settings"]["split"], r["settings"]["design_budget"]) for r in recs} == {("val", 320)}
        a = report(recs, tmp_path / name)["groups"]["all"]
        assert (tmp_path / name / "compare.md").read_text() == (d / "compare.md").read_text()
        wins = [r["design"]["objective"] > r["families"][r["best_family"]]["objective"] for r in recs]
        b, f = a["beats_best_family"], a["force_saving_vs_best_family"]
        dz = np.array([r["design"]["holding_force_N"] for r in recs])
        fz = np.array([r["families"][r["best_family"]]["holding_force_N"] for r in recs])
        t = [json.loads(line)["design_s"] for line in (d / "timings.jsonl").read_text().splitlines()[24:]]
        cells[name] = [f"{sum(wins)} of 48: {100 * b['value']:.1f} % [{100 * b['ci95_low']:.1f} %, "
                       f"{100 * b['ci95_high']:.1f} %]", f"{sum(wins[24:])} of 24",
                       f"{a['mean_force_design_N']:.2f} / {a['mean_force_best_family_N']:.2f} N: "
                       f"{100 * f['value']:.1f} % less [{100 * f['ci95_low']:.1f} %, {100 * f['ci95_high']:.1f} %]",
                       f"{int((dz < fz).sum())} of 48 parts (median ratio {np.median(dz / fz):.2f})",
                       f"{np.mean(t):.0f} s a part ({min(t):.0f}-{max(t):.0f} s)"]
        assert f["value"] < 0.2  # the force goal's point estimate is missed on validation by both
    for i, label in enumerate(("design beats its best family", "the new 24 parts alone",
                               "mean worst force: design / best family", "design's worst force below the best "
                               "family's", "the design's search, new parts, 2 workers alone")):
        assert f"| {label} | {cells['masked'][i]} | {cells['token'][i]} |" in doc, label
    proc = run_cli("design-compare", "--versus", str(runs["masked"] / "records.jsonl"),
                   str(runs["token"] / "records.jsonl"), "--out", str(tmp_path / "v"))
    assert proc.returncode == 0, proc.stderr
    committed = held / "versus48"
    assert (tmp_path / "v" / "versus.md").read_text() == (committed / "versus.md").read_text()
    v = json.loads((committed / "versus.json").read_text())
    got = json.loads((tmp_path / "v" / "versus.json").read_text())
    assert {k: x for k, x in got.items() if k != "records"} == {k: x for k, x in v.items() if k != "records"}
    o, lf, s = v["higher_objective"], v["lower_force"], v["force_saving_a_vs_b"]
    assert o["sign_test_p"] > 0.05  # the rule fixed beforehand: masked not significantly better
    assert (f"each has the higher objective on {o['a']} parts ({o['equal']} equal; sign test p = "
            f"{o['sign_test_p']:.2f}), and the lower worst force on {lf['a']} (p = {lf['sign_test_p']:.2f})") in doc
    assert o["a"] == o["b"] and lf["a"] == lf["b"]
    assert (f"`masked`'s mean worst force is {100 * s['value']:.1f} % lower than the token's, with an interval of "
            f"{100 * s['ci95_low']:.1f} % to {100 * s['ci95_high']:.1f} %") in doc
    bad = run_cli("design-compare", "--versus", str(runs["masked"] / "records.jsonl"),
                  str(data / "design-compare-test-equal-both48" / "records.jsonl"), "--out", str(tmp_path / "x"))
    assert bad.returncode == 2 and "different splits" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1


def test_decays_stopped_early_left_the_validation_records_as_they_were():
    """docs/design.md, "Decays that stop once they cannot matter": the 6-part validation comparison run with
    the decays stopped early has, part by part, the records of the 48-part run made before that change (same
    parts, settings and seed; the weights then went by their folder's name, the same tensors)."""
    from grammargrasp.design.compare import read_records

    data = ROOT / "docs" / "data"
    new = read_records(data / "design-compare-val6-decays" / "records.jsonl")
    old = {r["sample"]: r for r in read_records(data / "design-compare-val-mask-from" / "token48" / "records.jsonl")}
    assert len(new) == 6 and [r["sample"] for r in new] == list(old)[:6]
    for r in new:
        before = old[r["sample"]]
        assert r["settings"] == {**before["settings"], "weights": "masked-frozen"}
        assert {k: v for k, v in r.items() if k != "settings"} == {k: v for k, v in before.items() if k != "settings"}
    doc = " ".join((ROOT / "docs" / "design.md").read_text().split())
    assert "`design-compare --split val --parts 6 --design-budget 320 --starts both`" in doc
    summary = json.loads((data / "grasps1500_summary.json").read_text())
    u = summary["unstable"]
    assert u["in_the_grip_decay"] == 0 and f"0 of the {u['held_through_the_hold']:,} grasps held" in doc
    grasps = " ".join((ROOT / "docs" / "grasps.md").read_text().split())
    assert (f"{u['episodes']} episodes unstable, none of them in the grip decay, of the "
            f"{u['held_through_the_hold']:,} held through the hold") in grasps
