"""The scale of the eq. (23) penalty against the grasp quality, measured on the simulator.

The latent agent's reward is ``f(quality) - alpha P_T - beta P_G`` (eq. 23), with the penalties in
AE3's standardised units (per-element mean of squares, :mod:`.explore.spaces`). For the penalty to
keep decoded latents plausible without outweighing grasping, its mean at the exploration spread the
agent starts with must stay small beside how much the quality varies within a batch: the project's
rule is ``mean(alpha P_T + beta P_G) <= 10 % of std(quality)`` over one batch. :func:`penalty_scale`
measures, per task, the batch's mean ``P_T`` and ``P_G`` and ``std(quality)`` at the matched spread,
and the largest common weight ``alpha = beta`` the rule allows; ``grammargrasp bench penalty``
reports them over tasks of the training split (never the test split: the weights are chosen there).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .experiments import Task, TaskWorld

RULE = 0.10
"""The mean penalty may be at most this share of the quality's standard deviation over a batch."""


def penalty_scale(world: TaskWorld, tasks: Sequence[Task], batch: int, rng: np.random.Generator) -> list[dict]:
    """Per task: the mean standardised penalties, the quality's std and the largest alpha = beta of RULE,
    over ``batch`` latent perturbations drawn at the task's matched initial spread and run in MuJoCo."""
    rows = []
    for task in tasks:
        space = world.latent_space(task)
        delta = space.initial_std()[None, :] * rng.standard_normal((batch, space.dim))  # (B, m_C)
        sample = space.to_poses(delta)
        outcomes = world.objective(task)(sample.poses)
        quality = np.array([o.quality for o in outcomes])
        pt, pg = float(np.mean(sample.target_penalty)), float(np.mean(sample.gripper_penalty))
        sd = float(quality.std())
        rows.append({"target": task.target, "fingertip": task.fingertip, "penalty_target_mean": pt,
                     "penalty_gripper_mean": pg, "quality_std": sd,
                     "success_rate": float(np.mean([o.success for o in outcomes])),
                     "max_weight": RULE * sd / (pt + pg) if pt + pg > 0 else float("inf")})
    return rows


def summarize_scale(rows: Sequence[dict]) -> dict:
    """Over the tasks whose batch varied in quality: the spread of max_weight and the raw ratio."""
    varied = [r for r in rows if r["quality_std"] > 0]
    w = np.array([r["max_weight"] for r in varied])
    ratio = np.array([(r["penalty_target_mean"] + r["penalty_gripper_mean"]) / r["quality_std"] for r in varied])
    nan = float("nan")
    return {"tasks": len(rows), "tasks_with_quality_spread": len(varied),
            "max_weight_min": float(w.min()) if len(w) else nan,
            "max_weight_p10": float(np.quantile(w, 0.1)) if len(w) else nan,
            "max_weight_median": float(np.median(w)) if len(w) else nan,
            "unweighted_penalty_over_quality_std_median": float(np.median(ratio)) if len(ratio) else nan,
            "penalty_target_mean": float(np.mean([r["penalty_target_mean"] for r in rows])),
            "penalty_gripper_mean": float(np.mean([r["penalty_gripper_mean"] for r in rows])),
            "quality_std_mean": float(np.mean([r["quality_std"] for r in rows]))}


FAILING_BATCHES = (5, 10, 20)
"""After how many all-failing batches :func:`spread_without_success` reports the spread kept."""


def spread_without_success(world: TaskWorld, task: Task, seed: int, batches: int = max(FAILING_BATCHES)) -> dict:
    """What PoWER does to the latent agent's spread on ``task`` while no episode succeeds, per penalty rule.

    Every episode is taken to fail (quality 0: no simulation is run), so the returns are ``-alpha P_T -
    beta P_G`` with the terms charged on every episode (``every``) and all 0 when they are charged on held
    grasps only (``success``). The default explorer runs ``batches`` batches of the task's latent space
    (screened as the agent's is); reported per rule: the mean over components of the policy spread over its
    initial value after each of :data:`FAILING_BATCHES`, and the executed spread (mm, deg) of the first and
    the last batch. The pose agent from the same start (``pose-learned-start``) is reported beside them.
    """
    from .explore import make_explorer
    from .explore.loop import DEFAULT_REWARD, pose_spread
    from .explore.reward import compute_rewards
    from .explore.synthetic import ScriptedOutcome

    spaces = {"every": world.latent_space(task, penalty_on="every"),
              "success": world.latent_space(task, penalty_on="success"),
              "pose-learned-start": world.learned_start_pose_space(task)}
    out: dict = {"task": [task.target, task.fingertip]}
    for name, space in spaces.items():
        explorer = make_explorer("power", space)
        rng = np.random.default_rng(np.random.SeedSequence(seed))
        kept, spreads = {}, []
        for b in range(batches):
            params = explorer.ask(rng)
            k = getattr(space, "oversample", 1)
            if k > 1 and space.screens(b):
                pool = np.vstack([params, *(explorer.ask(rng) for _ in range(k - 1))])
                params = pool[space.select(pool, len(params))]
            sample = space.to_poses(params)
            failed = [ScriptedOutcome(False, 0.0)] * len(params)
            explorer.tell(params, compute_rewards(failed, sample, DEFAULT_REWARD).total)
            if b + 1 in FAILING_BATCHES:
                kept[str(b + 1)] = float(np.mean(explorer.std / space.initial_std()))
            if b in (0, batches - 1):
                spreads.append(pose_spread(sample.poses))
        out[name] = {"std_kept": kept, "first_batch_mm_deg": list(spreads[0]), "last_batch_mm_deg": list(spreads[-1])}
    return out


def summarize_failing(rows: Sequence[dict]) -> dict:
    """Means over tasks of :func:`spread_without_success`'s figures, per rule."""
    names = [k for k in rows[0] if k != "task"] if rows else []
    return {n: {"std_kept": {b: float(np.mean([r[n]["std_kept"][b] for r in rows])) for b in rows[0][n]["std_kept"]},
                "first_batch_mm_deg": np.mean([r[n]["first_batch_mm_deg"] for r in rows], axis=0).tolist(),
                "last_batch_mm_deg": np.mean([r[n]["last_batch_mm_deg"] for r in rows], axis=0).tolist()}
            for n in names}


def decoder_sensitivity(world: TaskWorld, task: Task) -> dict:
    """How far the latent agent's decoded pose moves per matched-spread step of z_C, direction by direction.

    At the task's anchored latent space (the agent's start and matched spread ``s``): the singular values
    of :func:`~grammargrasp.experiments.pose_jacobian` times ``s`` (pose-agent stds per step, falling), and
    those of its position rows in mm and of its quaternion rows as rotation angles in degrees (a small
    rotation by ``theta`` moves a unit quaternion by ``theta / 2``). No episode is run.
    """
    from .experiments import pose_jacobian
    from .explore import PoseSpaceConfig

    space = world.latent_space(task, penalty_on="success")
    s = float(space.config.std)
    jac = pose_jacobian(space.decode, space.z_c)
    c = PoseSpaceConfig()
    return {"task": [task.target, task.fingertip], "matched_std": s,
            "pose_std_per_step": (np.linalg.svd(jac, compute_uv=False) * s).tolist(),
            "mm_per_step": (np.linalg.svd(jac[:3] * c.position_std, compute_uv=False) * 1000 * s).tolist(),
            "deg_per_step": (np.degrees(2 * np.linalg.svd(jac[3:] * c.quaternion_std, compute_uv=False)[:3]) * s)
            .tolist()}


def summarize_sensitivity(rows: Sequence[dict]) -> dict:
    """Medians over tasks of :func:`decoder_sensitivity`'s figures and of the ratios that say how unequal
    the directions are: the strongest pose direction over the sixth (the weakest of a latent with fewer
    than 6 dimensions), and the strongest rotation over the weakest (and the same for position)."""
    def med(key: str) -> list[float]:
        return np.median([r[key] for r in rows], axis=0).tolist()

    return {"tasks": len(rows), "pose_std_per_step_median": med("pose_std_per_step"),
            "mm_per_step_median": med("mm_per_step"), "deg_per_step_median": med("deg_per_step"),
            "pose_ratio_1_to_6_median": float(np.median([v[0] / v[min(5, len(v) - 1)]
                                                         for v in (r["pose_std_per_step"] for r in rows)])),
            "rotation_ratio_median": float(np.median([r["deg_per_step"][0] / r["deg_per_step"][2] for r in rows])),
            "position_ratio_median": float(np.median([r["mm_per_step"][0] / r["mm_per_step"][2] for r in rows]))}
