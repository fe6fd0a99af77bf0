"""Adaptation protocol: exact episode counts on scripted objectives, censoring, pairing, bootstrap, figures."""

from __future__ import annotations

import json

import numpy as np
import pytest

from grammargrasp.errors import InputError
from grammargrasp.explore import (
    AdaptConfig,
    Agent,
    ChangePair,
    PoseSpace,
    StopConfig,
    plot_curves,
    run_adaptation,
    run_protocol,
    summarize,
)
from grammargrasp.explore.adapt import read_records
from grammargrasp.explore.bench import main as bench_main
from grammargrasp.explore.bench import synthetic_protocol
from grammargrasp.explore.stats import rolling_success
from grammargrasp.explore.synthetic import ScriptedObjective

SCRIPTS = {
    "late": lambda i: i >= 15,  # fails 15 times, then always succeeds
    "four_in_five": lambda i: i % 5 != 0,  # exactly 16 of every 20 consecutive episodes
    "never": lambda i: False,
    "always": lambda i: True,
}


def _pose_agent(calls=None):
    space = PoseSpace()

    def space_for(task):
        if calls is not None:
            calls.append(task)
        return space
    return Agent("pose", space_for)


def _scripted(task):
    return ScriptedObjective(SCRIPTS[task])


CFG = AdaptConfig(phase1_budget=100, phase2_budget=45, stop=StopConfig(window=20, threshold=0.8))


def test_scripted_counts_exact():
    calls: list = []
    pair = ChangePair("p", "gripper", "late", "four_in_five")
    rec = run_adaptation(pair, 0, _pose_agent(calls), _scripted, seed=0, config=CFG)
    # phase 1: successes from episode 16 on; the window of 20 first holds 16 at episode 31 (batch of 10 -> 40 run)
    assert rec.phase1.reached_at == 31 and rec.phase1.episodes_run == 40
    # phase 2: a fresh window; 16/20 = 0.8 exactly at episode 20
    assert rec.phase2.reached_at == 20 and rec.phase2.episodes_run == 20
    assert rec.phase2.first_batch_success == pytest.approx(0.8)
    assert rec.phase1.first_batch_success == 0.0
    assert calls == ["late", "four_in_five"]  # the space is rebuilt for the new task


def test_censored_at_the_cap():
    rec = run_adaptation(ChangePair("p", "target", "always", "never"), 0, _pose_agent(), _scripted, 0, CFG)
    assert rec.phase1.reached_at == 20
    assert rec.phase2.reached_at is None and not rec.phase2.reached
    assert rec.phase2.episodes_run == 45 == rec.phase2.cap  # the cut last batch is run too
    a = summarize([rec])["agents"]["pose"]["all"]
    assert (a["runs"], a["phase2_runs_scored"], a["phase2_reached"], a["phase2_censored"]) == (1, 1, 0, 1)
    assert a["phase2_rmst_episodes"] == 45.0  # censored at the cap: the restricted mean is the cap, flagged censored


def test_policy_carries_over_and_memory_is_forgotten(tmp_path):
    run_adaptation(ChangePair("p", "gripper", "late", "never"), 0, _pose_agent(), _scripted, 0, CFG, tmp_path)
    d = tmp_path / "pose" / "p" / "seed0"
    end1 = json.loads((d / "phase1.jsonl.state.json").read_text())["explorer"]
    first2 = json.loads((d / "phase2.jsonl").read_text().splitlines()[0])
    assert first2["policy_mean"] == end1["mean"] and first2["policy_std"] == end1["std"]
    assert end1["mean"] != PoseSpace().initial_mean().tolist()
    assert max(end1["memory_rewards"]) == 1.0  # phase 1 remembered successes ...
    end2 = json.loads((d / "phase2.jsonl.state.json").read_text())["explorer"]
    assert end2["memory_rewards"] == [0.0] * 10  # ... which the change wiped: only phase-2 failures remain


def test_rolling_success_and_carry_forward():
    r = rolling_success([False, True, True, True], window=2, length=6)
    np.testing.assert_allclose(r, [0.0, 0.5, 1.0, 1.0, 1.0, 1.0])


def test_protocol_on_synthetic_latent_vs_pose(tmp_path):
    pairs, agents, objective_for = synthetic_protocol(2, seed=0)
    cfg = AdaptConfig(phase1_budget=200, phase2_budget=100)
    recs = run_protocol(pairs, agents, objective_for, [0], cfg, log_dir=tmp_path, progress=False)
    assert [(r.agent, r.pair) for r in recs] == [("latent", "p0"), ("pose", "p0"), ("latent", "p1"), ("pose", "p1")]
    # the shared encoder bias learned in phase 1 carries to the new anchor: the latent agent succeeds at once
    for r in recs:
        if r.agent == "latent":
            assert r.phase1.reached and r.phase2.first_batch_success >= 0.5
    assert read_records(tmp_path / "records.jsonl") == recs
    lines = (tmp_path / "latent" / "p0" / "seed0" / "phase2.jsonl").read_text().splitlines()
    assert json.loads(lines[0])["episode"] == 0
    png = plot_curves(recs, tmp_path / "curves.png")
    assert png.stat().st_size > 10_000
    again = run_protocol(pairs, agents, objective_for, [0], cfg, progress=False)
    assert [r.phase2.successes for r in again] == [r.phase2.successes for r in recs]  # deterministic


def test_unique_names_required():
    pair = ChangePair("p", "gripper", "late", "always")
    with pytest.raises(InputError):
        run_protocol([pair, pair], [_pose_agent()], _scripted, [0], CFG, progress=False)
    with pytest.raises(InputError):
        ChangePair("p", "colour", 1, 2)


def test_bench_adapt_smoke(tmp_path, capsys):
    bench_main(["adapt", "--pairs", "1", "--seeds", "1", "--budget", "60", "--out", str(tmp_path),
                "--json", str(tmp_path / "s.json")])
    assert "improvement" in capsys.readouterr().out
    assert "agents" in json.loads((tmp_path / "s.json").read_text())


def test_run_order_hands_out_every_latent_agents_runs_first_keeping_the_job_order():
    from grammargrasp.adaptation import AdaptJob, WorldSpec, run_order
    from grammargrasp.experiments import DEFAULT_AGENTS

    spec = WorldSpec("t.h5", "f.h5", None)
    pairs = [ChangePair(f"p{i}", "gripper", i, i + 1) for i in range(2)]
    jobs = [AdaptJob(spec, i, p, s, a, "power", CFG, None) for i, p in enumerate(pairs) for s in range(2)
            for a in (*DEFAULT_AGENTS, "latent")]
    order = run_order(jobs)
    assert sorted(order, key=jobs.index) == jobs  # a permutation
    latent = [j for j in order if j.agent.startswith("latent")]
    assert order[:len(latent)] == latent and len(latent) == 8  # latent-aligned-reopen and latent, 2 pairs x 2 seeds
    assert [j.key for j in latent] == [j.key for j in jobs if j.agent.startswith("latent")]
    assert [j.key for j in order[len(latent):]] == [j.key for j in jobs if not j.agent.startswith("latent")]
