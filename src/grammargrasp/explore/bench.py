"""Synthetic benchmarks of the exploration core (no simulator, no autoencoders).

``rules`` (registered explorers) and ``power`` (PoWER settings): every explorer learns one bump task
per seed (:mod:`.synthetic`) in the pose space and in a synthetic latent space, up to eq. (28);
reports the fraction that reached it and the episodes it took.
``adapt``: the adaptation protocol on synthetic change pairs, latent vs pose agent, with the summary
and the learning-curve PNG.

    python -m grammargrasp.explore.bench rules --seeds 20 --budget 600
    python -m grammargrasp.explore.bench power --seeds 20 --budget 600 [--noise 0.1]
    python -m grammargrasp.explore.bench adapt --pairs 6 --seeds 3 --out runs/adapt_synthetic
"""

from __future__ import annotations

import argparse
import logging
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from ..output import write_json
from ..rotations import canonical, quat_multiply
from .adapt import AdaptConfig, Agent, ChangePair, run_protocol
from .base import Explorer, SearchSpace
from .loop import EXPLORERS, make_explorer, run
from .power import PoWERConfig
from .spaces import PoseSpace
from .stats import plot_curves
from .survival import summarize
from .synthetic import BumpObjective, SyntheticLatent

log = logging.getLogger(__name__)

LATENT_K = 6
LATENT_BIAS = 2.5


def random_pose_task(rng: np.random.Generator, start: np.ndarray, distance: float = 0.025,
                     angle: float = 0.4) -> tuple[float, ...]:
    """An optimum ``distance`` m and ``angle`` rad away from ``start`` in random directions."""
    d = rng.standard_normal(3)
    axis = rng.standard_normal(3)
    axis /= np.linalg.norm(axis)
    rot = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
    q = canonical(quat_multiply(rot, start[3:]))
    return tuple(np.concatenate([start[:3] + distance * d / np.linalg.norm(d), q]).tolist())


POWER_VARIANTS: dict[str, PoWERConfig] = {
    "episodic/shift": PoWERConfig(rule="episodic", positive="shift"),
    "episodic/clip": PoWERConfig(rule="episodic", positive="clip"),
    "episodic/shift/K=20": PoWERConfig(rule="episodic", positive="shift", best_k=20),
    "paper/shift/eta=1": PoWERConfig(rule="paper", positive="shift"),
    "paper/clip/eta=1": PoWERConfig(rule="paper", positive="clip"),
    "paper/shift/eta=0.5": PoWERConfig(rule="paper", positive="shift", eta=0.5),
    "paper/clip/fixed-std": PoWERConfig(rule="paper", positive="clip", adapt_std=False),
}
"""PoWER settings compared by ``bench power``."""


def synthetic_task(space_name: str, seed: int, noise: float = 0.0) -> tuple[SearchSpace, BumpObjective, int]:
    """(space, objective, run seed) of benchmark task ``seed`` in the pose or the synthetic latent space."""
    task_ss, run_ss = np.random.SeedSequence(seed).spawn(2)
    task_rng = np.random.default_rng(task_ss)
    run_seed = int(run_ss.generate_state(1)[0])
    if space_name == "pose":
        space: SearchSpace = PoseSpace()
        return space, BumpObjective(random_pose_task(task_rng, space.initial_mean()), noise=noise), run_seed
    syn = SyntheticLatent(task_rng, k=LATENT_K, bias=LATENT_BIAS)
    z_star = task_rng.standard_normal(LATENT_K)
    return syn.space(syn.encode(z_star, task_rng)), BumpObjective(syn.task_optimum(z_star), noise=noise), run_seed


def benchmark(factories: dict[str, Callable[[SearchSpace], Explorer]], seeds: Sequence[int], budget: int,
              noise: float = 0.0) -> dict[str, Any]:
    """Per space and explorer: runs, reached, mean / median episodes to eq. (28) over those that reached."""
    out: dict[str, Any] = {}
    for space_name in ("pose", "latent"):
        for name, factory in factories.items():
            eps: list[int | None] = []
            for seed in seeds:
                space, objective, run_seed = synthetic_task(space_name, seed, noise)
                eps.append(run(objective, space, factory(space), budget, run_seed, progress=False).reached_at)
            done = np.array([e for e in eps if e is not None], dtype=float)
            out[f"{space_name}/{name}"] = {
                "runs": len(eps), "reached": len(done),
                "episodes_mean": float(done.mean()) if len(done) else float("nan"),
                "episodes_median": float(np.median(done)) if len(done) else float("nan"),
                "episodes": eps}
            log.info("%s/%s: %s", space_name, name, out[f"{space_name}/{name}"])
    return out


def synthetic_protocol(n_pairs: int, seed: int = 0) -> tuple[list[ChangePair], list[Agent], Any]:
    """Change pairs over synthetic tasks, the latent and pose agents, and ``objective_for``."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    syn = SyntheticLatent(rng, k=LATENT_K, bias=LATENT_BIAS)
    tasks = rng.standard_normal((2 * n_pairs, LATENT_K))  # true latents of the tasks
    anchors = {t: syn.encode(tasks[t], np.random.default_rng(np.random.SeedSequence([seed, t])))
               for t in range(len(tasks))}
    pairs = [ChangePair(f"p{i}", "gripper" if i % 2 == 0 else "target", 2 * i, 2 * i + 1) for i in range(n_pairs)]
    pose_space = PoseSpace()
    agents = [Agent("latent", lambda t: syn.space(anchors[t])), Agent("pose", lambda t: pose_space)]

    def objective_for(t: int) -> BumpObjective:
        return BumpObjective(syn.task_optimum(tasks[t]))

    return pairs, agents, objective_for


def _power(space: SearchSpace, config: PoWERConfig) -> Explorer:
    return make_explorer("power", space, config)


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m grammargrasp.explore.bench", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    r = sub.add_parser("rules", help="compare the registered explorers on synthetic bump tasks")
    r.add_argument("--explorers", default=",".join(EXPLORERS))
    w = sub.add_parser("power", help="compare PoWER settings (rule, positive returns, K, eta) on the same tasks")
    for p in (r, w):
        p.add_argument("--seeds", type=int, default=20)
        p.add_argument("--budget", type=int, default=600)
        p.add_argument("--noise", type=float, default=0.0, help="std of the additive quality noise")
    a = sub.add_parser("adapt", help="the adaptation protocol on synthetic change pairs")
    a.add_argument("--pairs", type=int, default=6)
    a.add_argument("--seeds", type=int, default=3)
    a.add_argument("--budget", type=int, default=400)
    a.add_argument("--explorer", default="power")
    a.add_argument("--out", type=Path, default=Path("runs/adapt_synthetic"))
    for p in (r, w, a):
        p.add_argument("--json", type=Path, default=None, help="write the figures as JSON here")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    if args.what in ("rules", "power"):
        if args.what == "rules":
            unknown = set(args.explorers.split(",")) - set(EXPLORERS)
            if unknown:
                ap.error(f"unknown explorers {sorted(unknown)}: choose from {', '.join(EXPLORERS)}")
            factories = {n: partial(make_explorer, n) for n in args.explorers.split(",")}
        else:
            factories = {n: partial(_power, config=c) for n, c in POWER_VARIANTS.items()}
        res = benchmark(factories, list(range(args.seeds)), args.budget, args.noise)
        print(f"{'space/explorer':<30} reached   mean  median  (budget {args.budget}, {args.seeds} seeds, "
              f"noise {args.noise})")
        for k, v in res.items():
            print(f"{k:<30} {v['reached']:>3}/{v['runs']:<3} {v['episodes_mean']:6.1f} {v['episodes_median']:6.1f}")
    else:
        pairs, agents, objective_for = synthetic_protocol(args.pairs)
        agents = [Agent(ag.name, ag.space_for, args.explorer) for ag in agents]
        cfg = AdaptConfig(phase1_budget=args.budget, phase2_budget=args.budget)
        records = run_protocol(pairs, agents, objective_for, list(range(args.seeds)), cfg, args.out)
        res = summarize(records)
        png = plot_curves(records, args.out / "curves.png")
        for agent, s in res["agents"].items():
            v = s["all"]
            print(f"{agent:<7} phase 1 reached {v['phase1_reached']}/{v['runs']}, "
                  f"RMST {v['phase1_rmst_episodes']:.1f}; "
                  f"phase 2 reached {v['phase2_reached']}/{v['phase2_runs_scored']}, RMST "
                  f"{v['phase2_rmst_episodes']:.1f}, zero-shot success {v['zero_shot_success']:.2f}")
        iv = res["improvement"]["latent_vs_pose"]["all"]["phase2"]
        print(f"improvement after the change (1 - RMST latent / RMST pose): {iv['value']:.3f} "
              f"[{iv['ci95_low']:.3f}, {iv['ci95_high']:.3f}] over {iv['pairs']} pairs; curves {png}")
    if args.json:
        write_json(args.json, res, indent=2, sort_keys=True, newline=True)


if __name__ == "__main__":
    main()
