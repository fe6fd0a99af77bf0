"""The adaptation experiment as a whole: settings, held-out task pools, pair selection, and the runs.

Every (pair, seed, agent) run is one job (:class:`AdaptJob`), run whole and serial inside, on this
process, local processes or a Ray cluster (:mod:`.parallel`). Records are appended as runs finish
and rewritten in the fixed job order at the end, so ``records.jsonl`` has the same bytes whatever the
backend, the worker count or the kills in between; a rerun of the same command runs only what is
missing. Wall times go to ``timings.jsonl`` beside it.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError
from .experiments import AGENTS, DEFAULT_AGENTS, Task, TaskWorld, feasible_pairs, make_agents
from .explore import AdaptConfig, ChangePair
from .output import config_json, write_json
from .runfolder import check_same_settings

SPLITS = ("test", "val", "train", "all")
"""Task pools: the autoencoders' held-out test split (the default), validation, training, or everything."""


def task_pools(targets: str | Path, fingertips: str | Path, training: dict | None,
               split: str = "test") -> tuple[np.ndarray, np.ndarray]:
    """(target sample indices, fingertip design indices) of ``split``, by the weights' training config.

    The split is the autoencoders' own: parts (of the target dataset) and designs (of the fingertip
    dataset) are split by ``split_by_group`` with the training config's ``split_seed``, ``val_fraction``
    and ``test_fraction``, so ``test`` holds only parts and designs the weights never saw (when the
    datasets are the ones they were trained on). ``all`` takes every sample and design.
    """
    from .dataset import open_dataset
    from .train.data import split_by_group

    if split not in SPLITS:
        raise InputError(f"unknown split {split!r}: choose one of {', '.join(SPLITS)}")
    with open_dataset(targets, "targets", ("samples/part_index",)) as f:
        part_index = f["samples/part_index"][:].astype(np.int64)
    with open_dataset(fingertips, "fingertips", ("samples/design_index", "designs/voxels")) as f:
        design_index = f["samples/design_index"][:].astype(np.int64)
        n_designs = f["designs/voxels"].shape[0]
    if split == "all":
        return np.arange(len(part_index)), np.arange(n_designs)
    t = training or {}
    try:
        seed, val, test = int(t["split_seed"]), float(t["val_fraction"]), float(t["test_fraction"])
    except (KeyError, TypeError, ValueError):
        raise InputError("the weights' sidecar has no split settings (split_seed, val_fraction, test_fraction): "
                         "use --split all") from None
    rows_t = split_by_group(part_index, val, test, seed, "parts")[split]
    rows_g = split_by_group(design_index, val, test, seed, "designs")[split]
    return np.sort(rows_t), np.unique(design_index[rows_g])



@dataclass(frozen=True)
class AdaptExperiment:
    """Settings of one adaptation experiment (`grammargrasp adapt`)."""

    pairs_per_kind: int = 20
    """Change pairs of each kind (gripper change, target change); the paper's scale is >= 20."""
    seeds: int = 5
    """Seeds per pair."""
    budget: int = 400
    """Episode cap of each phase; runs that reach it are censored."""
    window: int = 20
    """M of eq. (28): the success rate is taken over the last M episodes."""
    threshold: float = 0.8
    """R_success of eq. (28)."""
    presearch: int = 24
    """Poses tried around the prior pose to call a task feasible."""
    explorer: str = "power"
    """Explorer of every agent."""
    kinds: tuple[str, ...] = ("gripper", "target")
    """Which changes to run."""
    agents: tuple[str, ...] = DEFAULT_AGENTS
    """Agents of :data:`AGENTS` to run."""
    split: str = "test"
    """Task pool: the autoencoders' held-out test split by default (see :func:`task_pools`)."""
    seed: int = 0
    """Seed of the pair selection (runs use seeds 0..seeds-1)."""

    def __post_init__(self) -> None:
        for name, flag in (("pairs_per_kind", "pairs"), ("seeds", "seeds"), ("budget", "budget"),
                           ("window", "window"), ("presearch", "presearch")):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v <= 0:
                raise InputError(f"AdaptExperiment.{name} (--{flag}) must be a positive integer, got {v!r}")
        if not 0 < self.threshold <= 1:
            raise InputError(f"AdaptExperiment.threshold (--threshold) must lie in (0, 1], got {self.threshold}")
        object.__setattr__(self, "kinds", tuple(self.kinds))
        object.__setattr__(self, "agents", tuple(self.agents))
        if not self.kinds or any(k not in ("gripper", "target") for k in self.kinds):
            raise InputError(f"AdaptExperiment.kinds {self.kinds}: use gripper and/or target "
                             "(--changes gripper,target)")
        if self.split not in SPLITS:
            raise InputError(f"AdaptExperiment.split {self.split!r} (--split): choose one of {', '.join(SPLITS)}")


@dataclass(frozen=True)
class WorldSpec:
    """What a worker needs to rebuild the experiment's TaskWorld: paths every worker must be able to read."""

    targets: str
    """Target dataset (.h5)."""
    fingertips: str
    """Fingertip dataset (.h5)."""
    weights: str | None = None
    """AE3 checkpoint or run folder; None = the shipped weights (installed with the package on every node)."""
    grasps: str | None = None
    """Grasp dataset of the kNN prior (agent pose-knn-prior); None = no prior."""

    def check_readable(self) -> None:
        import socket

        for p in (self.targets, self.fingertips, self.weights, self.grasps):
            if p is not None and not Path(p).exists():
                raise InputError(f"{socket.gethostname()} cannot read {p}: put the datasets and weights on a path "
                                 "that every worker shares (the same absolute path on each node)")

    def build(self) -> TaskWorld:
        from . import weights

        self.check_readable()
        # scenes of up to 16 tasks stay compiled: runs arrive in any order (longest first), not pair by pair
        return TaskWorld(self.targets, self.fingertips, weights.load(self.weights)[0], max_scenes=16,
                         grasps=self.grasps)


@dataclass(frozen=True)
class AdaptJob:
    """One (pair, seed, agent) run: everything a worker needs, in one picklable piece."""

    world: WorldSpec
    """Where the tasks and weights are."""
    pair_index: int
    """Index of the pair (it keys the run's seeds)."""
    pair: ChangePair
    """The change."""
    seed: int
    """The run's seed."""
    agent: str
    """Name in AGENTS."""
    explorer: str
    """Explorer name."""
    adapt: AdaptConfig
    """Budgets, stop rule and reward."""
    log_dir: str | None
    """Where each run's per-episode logs go (None: not written)."""

    @property
    def key(self) -> tuple[str, str, int]:
        return (self.agent, self.pair.name, self.seed)

    @property
    def name(self) -> str:
        return f"{self.agent} {self.pair.name} seed {self.seed}"


_WORLDS: dict[WorldSpec, TaskWorld] = {}
_WORLDS_PID = [os.getpid()]  # a forked worker starts with its parent's cache: its open files are not its own


def run_job(job: AdaptJob):
    """Run one job (in whatever process) on a cached TaskWorld; torch on one thread, so results do not
    depend on the backend."""
    import torch

    from .explore import run_adaptation

    if _WORLDS_PID[0] != os.getpid():
        _WORLDS.clear()
        _WORLDS_PID[0] = os.getpid()
    if job.world not in _WORLDS:
        _WORLDS[job.world] = job.world.build()
    world = _WORLDS[job.world]
    agent = make_agents(world, (job.agent,), job.explorer)[0]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return run_adaptation(job.pair, job.pair_index, agent, world.objective, job.seed, job.adapt,
                              log_dir=job.log_dir)
    finally:
        torch.set_num_threads(threads)


def select_pairs(world: TaskWorld, config: AdaptExperiment, out: Path, training: dict | None,
                 weights_id: str, progress: bool = False) -> list[ChangePair]:
    """The experiment's change pairs: read from OUT/pairs.json, or drawn from the split's pools and kept there.
    A folder that holds an experiment with other settings is refused, naming the settings that differ."""
    pairs_file = out / "pairs.json"
    settings = {**config_json(config), "targets": world.targets_path, "fingertips": world.fingertips_path,
                "weights": weights_id, **({"grasps": world.grasps_path} if world.grasps_path else {})}
    if pairs_file.exists():
        saved = json.loads(pairs_file.read_text())
        old = saved["settings"] if isinstance(saved["settings"], dict) else json.loads(saved["settings"])
        check_same_settings(old, settings, out, "an experiment", "use the same settings to resume, or another --out")
        return [ChangePair(p["name"], p["kind"], Task(*p["before"]), Task(*p["after"])) for p in saved["pairs"]]
    pool_t, pool_g = task_pools(world.targets_path, world.fingertips_path, training, config.split)
    rng = np.random.default_rng(np.random.SeedSequence(config.seed))
    pairs = [p for kind in config.kinds for p in feasible_pairs(world, kind, config.pairs_per_kind, rng, pool_t,
                                                                 pool_g, config.presearch, progress=progress)]
    write_json(pairs_file, {"settings": settings, "pools": {"targets": len(pool_t), "fingertips": len(pool_g)},
                            "pairs": [{"name": p.name, "kind": p.kind, "before": [p.before.target, p.before.fingertip],
                                       "after": [p.after.target, p.after.fingertip]} for p in pairs]},
               indent=1, sort_keys=True)
    return pairs


def run_order(jobs: list[AdaptJob]) -> list[AdaptJob]:
    """The order runs are handed to workers: every latent agent's runs first (they decode and take the most
    episodes; in the held-out experiment ``latent-transfer`` averaged 14.2 s a run against 10.0-11.9 s for
    the pose agents), so the short runs fill the end and no worker idles long while another finishes.
    The sort is stable, so within each group the fixed job order is kept."""
    return sorted(jobs, key=lambda j: not j.agent.startswith("latent"))


def run_experiment(spec: WorldSpec, config: AdaptExperiment, out: Path, training: dict | None = None,
                   weights_id: str = "", backend: str = "serial", workers: int = 1, address: str | None = None,
                   progress: bool = True, episode_logs: bool = True) -> list:
    """Select feasible pairs (kept in OUT/pairs.json), run every (pair, seed, agent) not yet in
    OUT/records.jsonl on the backend, appending each as it finishes, then write the records (and
    OUT/timings.jsonl) in the fixed job order; returns all records in that order. The same settings give
    the same records.jsonl bytes whatever the backend, the worker count or the kills in between."""
    from tqdm import tqdm

    from .explore import AdaptConfig, StopConfig
    from .explore.adapt import read_records, record_line, timing_line, timings_path, write_records
    from .parallel import check_backend, map_unordered

    check_backend(backend, workers, address)
    unknown = [a for a in config.agents if a not in AGENTS]
    if unknown or not config.agents:
        raise InputError(f"unknown agent(s) {', '.join(unknown) or '(none)'}: choose from {', '.join(AGENTS)}")
    out.mkdir(parents=True, exist_ok=True)
    spec.check_readable()
    with TaskWorld(spec.targets, spec.fingertips, grasps=spec.grasps) as world:  # the pre-search: simulator only
        pairs = select_pairs(world, config, out, training, weights_id, progress)
    records_file = out / "records.jsonl"
    done = {}
    if records_file.exists():
        for r in read_records(records_file, strict=False):  # a line cut by a kill, and what follows, is redone
            done[r.key] = r
        write_records(records_file, list(done.values()))
    adapt = AdaptConfig(phase1_budget=config.budget, phase2_budget=config.budget,
                        stop=StopConfig(window=config.window, threshold=config.threshold))
    log_dir = str(out / "episodes") if episode_logs else None
    jobs = [AdaptJob(spec, i, p, s, a, config.explorer, adapt, log_dir) for i, p in enumerate(pairs)
            for s in range(config.seeds) for a in config.agents]
    todo = run_order([j for j in jobs if j.key not in done])
    bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc=f"adapt ({backend}, {workers} worker(s))",
               unit="run", disable=not progress)
    try:
        # affinity: a worker keeps to the pairs it has met, so each task is anchored by one worker only
        for job, rec in map_unordered(run_job, todo, backend, workers, describe=lambda j: j.name, address=address,
                                      affinity=lambda j: j.pair_index):
            done[job.key] = rec
            with open(records_file, "a") as f:
                f.write(record_line(rec))
            with open(timings_path(records_file), "a") as f:
                f.write(timing_line(rec))
            bar.update(1)
    finally:
        bar.close()
    records = [done[j.key] for j in jobs]
    write_records(records_file, records)
    return records


@dataclass(frozen=True)
class AdaptResult:
    """What :func:`run_adapt` returns."""

    records: list
    """One :class:`~grammargrasp.explore.AdaptRecord` per (pair, seed, agent) run, in the fixed job order."""
    settings: dict
    """The experiment's settings, as kept in OUT/pairs.json."""


def run_adapt(targets: str | Path, fingertips: str | Path, out: str | Path,
              config: AdaptExperiment = AdaptExperiment(), weights: str | Path | None = None,
              backend: str = "serial", workers: int = 1, address: str | None = None, episode_logs: bool = True,
              progress: bool = True, grasps: str | Path | None = None) -> AdaptResult:
    """Run (or resume) the adaptation experiment into ``out``: what ``grammargrasp adapt`` runs.

    Checks that the datasets open and that the weights' grid is the targets', then runs
    :func:`run_experiment` (pairs in OUT/pairs.json, records in OUT/records.jsonl, resumable).
    ``weights``: an AE3 checkpoint or run folder, a shipped name, or None for the default shipped
    weights (``every-size``). ``grasps``: the grasp dataset of agent ``pose-knn-prior``'s prior (its train
    split only).
    ``explore.summarize(result.records)`` gives the tables' figures.
    """
    from . import weights as shipped
    from .dataset import open_dataset
    from .parallel import check_backend

    targets, fingertips, out = Path(targets), Path(fingertips), Path(out)
    check_backend(backend, workers, address)
    with open_dataset(targets, "targets", ("samples/voxels",)) as f:
        grid_t = int(f.attrs["grid_n"])
    with open_dataset(fingertips, "fingertips", ("designs/voxels",)):
        pass
    grammarizer, side = shipped.load(weights)
    if grammarizer.ae1.config.grid_n != grid_t:
        raise InputError(f"the weights are for a {grammarizer.ae1.config.grid_n}^3 target grid, {targets} is "
                         f"{grid_t}^3: use matching weights or data")
    if "pose-knn-prior" in config.agents and grasps is None:
        raise InputError("agent pose-knn-prior needs a grasp dataset for its prior: pass --grasps GRASPS.h5 "
                         "(made by `grammargrasp data grasps`)")
    if grasps is not None:
        with open_dataset(grasps, "grasps", ("candidates/pose",)):
            pass
    spec = WorldSpec(str(targets.resolve()), str(fingertips.resolve()),
                     None if weights is None else str(shipped.resolve(weights).resolve()),
                     None if grasps is None else str(Path(grasps).resolve()))
    records = run_experiment(spec, config, out, side.get("training"), side.get("weights_sha256", ""),
                             backend=backend, workers=workers, address=address, progress=progress,
                             episode_logs=episode_logs)
    return AdaptResult(records, json.loads((out / "pairs.json").read_text())["settings"])
