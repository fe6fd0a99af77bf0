"""``grammargrasp reproduce --scale quick|full``: the whole pipeline into one run folder, with report.md.

Stages: the target and fingertip datasets, AE1 and AE2, the simulated grasp dataset, the grasp-aware
AE3 (AE2's pose path, AE3 and the grasp head on the grasps; docs/grasp-aware.md), the evaluation on
held-out parts, and the adaptation experiment; then ``report.md`` puts the paper's Table I beside the measured
figures, with the time each stage took. Every stage resumes: rerun the same command after a kill.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Scale:
    """Sizes of one reproduction scale."""

    samples: int
    """Target samples (parts = samples x 24/140)."""
    designs: int
    """Fingertip designs (x 5 poses each)."""
    epochs: tuple[int, int, int]
    """Most epochs of AE1, AE2, AE3 (early stopping may end them sooner)."""
    pairs: int
    """Change pairs of each kind."""
    seeds: int
    """Seeds per pair."""
    budget: int
    """Episode cap of each adaptation phase."""
    grasp_pairs: int
    """(target, fingertip) pairs of the grasp dataset."""
    grasp_candidates: int
    """Candidate poses per pair."""
    pose_steps: int = 3_000
    """Adam steps of the refit of AE2's pose path to the grasp poses (``train ae3 --pose-steps``)."""


SCALES = {
    "quick": Scale(samples=2_800, designs=600, epochs=(6, 8, 20), pairs=3, seeds=2, budget=150, grasp_pairs=96,
                   grasp_candidates=24),
    "full": Scale(samples=140_000, designs=14_000, epochs=(50, 50, 100), pairs=20, seeds=5, budget=400,
                  grasp_pairs=4_000, grasp_candidates=64),
}


def register(sub: argparse._SubParsersAction) -> None:
    from ..parallel import BACKENDS

    p = sub.add_parser("reproduce", help="the paper's pipeline end to end, with report.md (quick or full)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scale", choices=tuple(SCALES), default="quick",
                   help="quick: small sizes, minutes; full: the paper's sizes, hours (default quick)")
    p.add_argument("--out", type=Path, default=None, help="run folder (default runs/reproduce-SCALE)")
    p.add_argument("--seed", type=int, default=0, help="seed of every stage (default 0)")
    p.add_argument("--workers", type=int, default=2,
                   help="processes for the datasets and the adaptation runs (default 2)")
    p.add_argument("--backend", choices=BACKENDS, default=None,
                   help="backend of the adaptation runs (default process when --workers > 1)")
    p.add_argument("--address", default=None, help="Ray cluster to join for the adaptation runs (--backend ray)")
    p.set_defaults(func=_reproduce)


class _Heartbeat:
    """Calls ``beat`` every ``every`` seconds on a daemon thread until :meth:`stop` (then once more)."""

    def __init__(self, beat, every: float = 30.0) -> None:
        import threading

        self._beat, self._stop = beat, threading.Event()
        self._thread = threading.Thread(target=self._loop, args=(every,), daemon=True, name="stage-clock")
        self._thread.start()

    def _loop(self, every: float) -> None:
        while not self._stop.wait(every):
            self._beat()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


class StageClock:
    """Runs named stages once each and keeps their wall times in ``OUT/stage_times.json``.

    A stage that was killed before it finished is rerun (and resumes its own work); the seconds it had
    already spent are kept by a heartbeat in ``OUT/stage_clock.json`` (every ``every`` seconds) and
    added to its time, so a reproduction resumed over several sessions reports its whole measured time.

    A stage that writes one dataset (``output``) records its content digest in ``OUT/stage_outputs.json``
    (:func:`..dataset.content_digest`: SHA-256 of its arrays and attributes, less the commit that wrote
    it). If the stage is done but its file is gone (deleted to save space, or the run folder's small
    files carried to another machine without the datasets), the stage is run again without adding to its
    time, and the new file must have the recorded digest: the datasets are deterministic, so anything
    else is an error, not a silent change of the data the later stages use.

    Deterministic means on one machine: numpy's OpenBLAS picks its kernels by CPU, and other kernels
    change the last bits of an eigendecomposition (the parts' principal inertias). So the first dataset
    stage also records the kernels it ran with (``OUT/stage_machine.json``), and a mismatch on a machine
    with other kernels names the ``OPENBLAS_CORETYPE`` that gives the first run's back.
    """

    def __init__(self, out: Path, every: float = 30.0) -> None:
        self.times_file, self.clock_file, self.every = out / "stage_times.json", out / "stage_clock.json", every
        self.outputs_file, self.machine_file = out / "stage_outputs.json", out / "stage_machine.json"
        self.times = json.loads(self.times_file.read_text()) if self.times_file.exists() else {}
        self.spent = json.loads(self.clock_file.read_text()) if self.clock_file.exists() else {}
        self.outputs = json.loads(self.outputs_file.read_text()) if self.outputs_file.exists() else {}

    def run(self, name: str, fn, output: Path | None = None, needed: bool = True) -> None:
        """Run stage ``name`` (``fn``) unless it is done; ``output``: the dataset it writes. ``needed``: whether
        a stage still to run reads that dataset; if not, a finished stage's missing dataset is not written
        again (the grasps once AE3 is trained, say)."""
        from ..output import write_json

        if name in self.times:
            if output is not None and not Path(output).exists() and not needed:
                print(f"[{name}] done before ({self.times[name]:.0f} s); {Path(output).name} is gone and no stage "
                      "left reads it: not written again", flush=True)
                return
            if output is not None and not Path(output).exists():
                print(f"[{name}] done before ({self.times[name]:.0f} s) but {Path(output).name} is gone: "
                      "writing it again (not counted)", flush=True)
                fn()
                self._check_output(name, Path(output))
                return
            print(f"[{name}] done before ({self.times[name]:.0f} s)")
            return
        before = float(self.spent.get(name, 0.0))
        print(f"[{name}] ..." + (f" (resumed; {before:.0f} s spent in earlier runs)" if before else ""), flush=True)
        t0 = time.perf_counter()
        beat = _Heartbeat(lambda: write_json(self.clock_file, {**self.spent, name: before + time.perf_counter() - t0},
                                             indent=1), self.every)
        try:
            fn()
        finally:
            beat.stop()
        self.times[name] = before + time.perf_counter() - t0
        if output is not None:
            self.outputs[name] = _digest(Path(output))
            write_json(self.outputs_file, self.outputs, indent=1)
            if not self.machine_file.exists():
                write_json(self.machine_file, {"openblas_core": openblas_core()}, indent=1)
        write_json(self.times_file, self.times, indent=1)
        self.spent.pop(name, None)
        write_json(self.clock_file, self.spent, indent=1)
        print(f"[{name}] {self.times[name]:.0f} s", flush=True)


    def _check_output(self, name: str, output: Path) -> None:
        from ..errors import InputError

        want, got = self.outputs.get(name), _digest(output)
        if want is None:
            self.outputs[name] = got
            from ..output import write_json

            write_json(self.outputs_file, self.outputs, indent=1)
        elif got != want:
            first = json.loads(self.machine_file.read_text()).get("openblas_core") if self.machine_file.exists() \
                else None
            here = openblas_core()
            if first and here and first != here:
                fix = (f"numpy's OpenBLAS ran {here} kernels here and {first} in the first run: rerun with "
                       f"OPENBLAS_CORETYPE={first}, or the whole reproduction in a new --out")
            else:
                fix = ("the later stages were made from the first; rerun with the first run's library versions and "
                       f"OpenBLAS kernels (here {here or 'unknown'}: set OPENBLAS_CORETYPE to the first machine's, "
                       "e.g. Haswell), or the whole reproduction in a new --out")
            raise InputError(f"{output} was written again but differs from the first run's (digest {got[:12]}... "
                             f"against {want[:12]}...): {fix}")


def openblas_core() -> str | None:
    """The kernels numpy's OpenBLAS runs on this machine ("Haswell", "SkylakeX", ...; OPENBLAS_CORETYPE
    overrides them), or None where that cannot be read."""
    import numpy  # noqa: F401  (loads the library threadpoolctl looks for)
    from threadpoolctl import threadpool_info

    return next((i.get("architecture") for i in threadpool_info() if i.get("internal_api") == "openblas"), None)


def _digest(path: Path) -> str:
    """The content digest of a dataset file; the SHA-256 of its bytes for any other file."""
    import hashlib

    import h5py

    from ..dataset import content_digest

    if h5py.is_hdf5(path):
        return content_digest(path)
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def table_one_figures(m: dict) -> dict:
    """The ``evaluate`` stage's metrics (``ae_metrics.json``) -> the figures :func:`..report.table_one` reads."""
    return {"ae1_accuracy": 100 * m["ae1"]["accuracy"], "ae1_iou": m["ae1"]["iou"],
            "ae2_accuracy": 100 * m["ae2"]["accuracy"], "ae2_iou": m["ae2"]["iou"],
            "ae2_pose_mm": m["ae2"]["pose_error_mm"], "ae2_pose_deg": m["ae2"]["pose_error_deg"],
            "ae3_accuracy": 100 * m["ae3"]["latent_accuracy"], "ae3_iou": m["ae3"]["target_iou"],
            "ae3_pose_mm": m["ae3"]["pose_error_mm"], "ae3_pose_deg": m["ae3"]["pose_error_deg"]}


def reproduce(scale_name: str | Scale, out: Path, seed: int = 0, workers: int = 2, backend: str | None = None,
              address: str | None = None) -> Path:
    """Run (or resume) every stage into ``out`` and write ``out/report.md``; returns its path.
    ``scale_name``: a key of :data:`SCALES`, or a :class:`Scale` of one's own (named "custom")."""
    from ..adaptation import AdaptExperiment, run_adapt
    from ..commands.adapt import write_report
    from ..fingertips.data import FingertipDataConfig, generate_fingertips
    from ..grasps import GraspDataConfig, generate_grasps
    from ..metrics import evaluate_checkpoint
    from ..output import write_json, write_text
    from ..report import table_one
    from ..targets import TargetConfig, generate_targets
    from ..train import AE1Config, AE2Config, AE3Config, train_ae1, train_ae2, train_ae3

    s = scale_name if isinstance(scale_name, Scale) else SCALES[scale_name]
    if isinstance(scale_name, Scale):
        scale_name = "custom"
    out.mkdir(parents=True, exist_ok=True)
    clock = StageClock(out)
    times, stage = clock.times, clock.run

    targets, tips = out / "targets.h5", out / "fingertips.h5"
    parts = max(24, round(s.samples * 24 / 140))
    stage("targets", lambda: generate_targets(targets, TargetConfig(parts=parts, samples=s.samples), seed,
                                              workers=workers), targets)
    stage("fingertips", lambda: generate_fingertips(tips, FingertipDataConfig(count=s.designs), seed,
                                                    workers=workers), tips)
    runs = {k: out / k for k in ("ae1", "ae2", "ae3")}

    def train(kind: str, fn, cfg) -> None:
        fn(cfg, resume=(runs[kind] / "config.json").exists())

    stage("ae1", lambda: train("ae1", train_ae1, AE1Config(data=str(targets), out=str(runs["ae1"]),
                                                           epochs=s.epochs[0], seed=seed)))
    stage("ae2", lambda: train("ae2", train_ae2, AE2Config(data=str(tips), out=str(runs["ae2"]),
                                                           epochs=s.epochs[1], seed=seed)))
    grasps = out / "grasps.h5"
    stage("grasps", lambda: generate_grasps(grasps, GraspDataConfig(
        targets=str(targets.resolve()), fingertips=str(tips.resolve()), pairs=s.grasp_pairs,
        candidates=s.grasp_candidates), seed, workers=workers), grasps, needed="ae3" not in times)
    stage("ae3", lambda: train("ae3", train_ae3, AE3Config(data=str(targets), fingertips=str(tips),
                                                           ae1=str(runs["ae1"]), ae2=str(runs["ae2"]),
                                                           grasps=str(grasps), out=str(runs["ae3"]),
                                                           epochs=s.epochs[2], seed=seed,
                                                           pose_steps=s.pose_steps)))
    metrics_file = out / "ae_metrics.json"

    def evaluate() -> None:
        m = {}
        for kind in ("ae1", "ae2", "ae3"):
            data, fingertips = (tips, None) if kind == "ae2" else (targets, tips if kind == "ae3" else None)
            m[kind] = evaluate_checkpoint(kind, runs[kind], data, fingertips=fingertips, split="test",
                                          plot=out / f"{kind}_reconstructions.png")
        write_json(metrics_file, m, indent=1, default=float)

    stage("evaluate", evaluate)
    def adapt() -> None:
        config = AdaptExperiment(pairs_per_kind=s.pairs, seeds=s.seeds, budget=s.budget, seed=seed)
        r = run_adapt(targets, tips, out / "adapt", config, runs["ae3"],
                      backend=backend or ("process" if workers > 1 else "serial"), workers=workers, address=address)
        write_report(r.records, out / "adapt", config.window, config.threshold, r.settings)

    stage("adapt", adapt)
    m = json.loads(metrics_file.read_text())
    summary = json.loads((out / "adapt" / "summary.json").read_text())
    ae = table_one_figures(m)
    adapt_md = (out / "adapt" / "adapt.md").read_text().split("\n", 2)[2]
    total = sum(times.values())
    lines = [f"# grammargrasp reproduction ({scale_name})", "",
             f"Command: `grammargrasp reproduce --scale {scale_name} --seed {seed}`; sizes: {s.samples:,} target "
             f"samples of {parts:,} parts, {s.designs:,} fingertip designs x 5 poses, {s.grasp_pairs:,} grasp "
             f"pairs x {s.grasp_candidates} candidates, epochs {s.epochs}, "
             f"{s.pairs} change pairs of each kind x {s.seeds} seeds, {s.budget} episodes per phase.", "",
             "## Table I: the paper's figures beside ours", "", table_one(ae, summary), "",
             "Accuracy is the paper's measure (share of elements within tolerance: voxels at 0.5, continuous "
             "values within 5%); IoU and pose errors are ours (docs/autoencoders.md).", "",
             "## Adaptation after a change", "", adapt_md.strip().replace("](km.png)", "](adapt/km.png)"), "",
             "![learning curves](adapt/curves.png)", "",
             "## Time per stage (this machine)", "", "| stage | seconds |", "| --- | --- |",
             *[f"| {k} | {v:.0f} |" for k, v in times.items()], f"| total | {total:.0f} |", ""]
    return write_text(out / "report.md", "\n".join(lines))


def _reproduce(args: argparse.Namespace) -> int:
    out = args.out or Path(f"runs/reproduce-{args.scale}")
    report = reproduce(args.scale, out, args.seed, args.workers, args.backend, args.address)
    print(f"wrote {report}")
    return 0
