"""Fingertip design (issue 12): the masked AE3, the robust objective, the printable STL and its reload."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from grammargrasp import checkpoint as ckpt
from grammargrasp.design.geometry import MOUNT_HOLES, check_printable, fit_to_mount, printable_mesh
from grammargrasp.design.objective import CONDITIONS, FORCE_WEIGHT, RobustObjective, robust_score
from grammargrasp.design.search import DesignConfig, design_part, explore_pad
from grammargrasp.environment import Environment
from grammargrasp.errors import InputError
from grammargrasp.fingertips import FAMILY_NAMES, MOUNT_Y, default_fingertip
from grammargrasp.fingertips.design import FINGERTIP_EXTENT
from grammargrasp.io import read_target
from grammargrasp.models import FusionAE, FusionAEConfig
from grammargrasp.sim import DEFAULT_CONFIG, SimTarget
from grammargrasp.sim.hand import fingertip_geometry
from grammargrasp.sim.outcome import make_outcome
from grammargrasp.train.mask import MASK_SCHEDULE, check_schedule, draw_masks, slot_ranges
from grammargrasp.voxels import cell_centres_1d

TINY = dict(channels=(2, 4, 4), hidden=16, batch_size=8, threads=1)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    from grammargrasp.fingertips.data import FingertipDataConfig, generate_fingertips
    from grammargrasp.grasps import GraspDataConfig, generate_grasps
    from grammargrasp.targets import TargetConfig, generate_targets
    from grammargrasp.train import AE1Config, AE2Config, AE3Config, train_ae1, train_ae2, train_ae3

    d = tmp_path_factory.mktemp("design")
    t = generate_targets(d / "t.h5", TargetConfig(parts=24, samples=48, edge_range=(0.04, 0.055)), seed=2,
                         progress=False)
    f = generate_fingertips(d / "f.h5", FingertipDataConfig(count=8, poses_per_design=2), seed=2, progress=False)
    r1 = train_ae1(AE1Config(data=str(t), out=str(d / "ae1"), epochs=1, latent=6, **TINY))
    r2 = train_ae2(AE2Config(data=str(f), out=str(d / "ae2"), epochs=1, latent=8, pose_latent=3, **TINY))
    g = generate_grasps(d / "g.h5", GraspDataConfig(targets=str(t), fingertips=str(f), pairs=30, candidates=8),
                        seed=2, progress=False)
    kw = dict(data=str(t), fingertips=str(f), ae1=str(r1.checkpoint), ae2=str(r2.checkpoint), grasps=str(g),
              latent=5, hidden=(12,), batch_size=16, threads=1, pose_steps=50, bank=32, head_hidden=(8,))
    masked = train_ae3(AE3Config(out=str(d / "ae3m"), epochs=2, mask_schedule=MASK_SCHEDULE, **kw))
    plain = train_ae3(AE3Config(out=str(d / "ae3"), epochs=2, **kw))
    return {"targets": t, "fingertips": f, "masked": masked, "plain": plain, "kw": kw, "dir": d}


@pytest.fixture(scope="module")
def designed(files):
    """One small design search on a part, its files written (no render: the reload test runs the episode)."""
    from grammargrasp.design.files import write_design

    gz, _ = ckpt.load_grammarizer(files["masked"].checkpoint)
    sample = read_target(files["targets"], 0)
    env = Environment.from_vector(sample.environment)
    cfg = DesignConfig(budget=3)
    result = design_part(sample, gz, env, cfg, progress=False)
    rec = write_design(files["dir"] / "out", sample, result, env, {"target": f"{files['targets']}:0"}, render=False)
    return {"gz": gz, "sample": sample, "env": env, "result": result, "record": rec, "out": files["dir"] / "out"}


# --- the masking schedule and the mask token ---------------------------------------------------------


def test_masks_follow_the_schedule_and_the_seed():
    m_t, k_g, m_g = 6, 5, 8
    s = slot_ranges(m_t, k_g, m_g)
    a = draw_masks(4000, m_t, k_g, m_g, MASK_SCHEDULE, torch.Generator().manual_seed(3))
    b = draw_masks(4000, m_t, k_g, m_g, MASK_SCHEDULE, torch.Generator().manual_seed(3))
    assert torch.equal(a, b)
    fg, fp, zt = a[:, s["fingertip"]], a[:, s["pose"]], a[:, s["target"]]
    assert fg.any(1).all()  # every masked copy hides some of F_G
    whole = fg.all(1)
    modes = {"fingertip": whole & ~fp.any(1) & ~zt.any(1), "fingertip_part": ~whole,
             "fingertip_pose": whole & fp.all(1), "fingertip_target": whole & zt.all(1)}
    shares = np.array([float(v.float().mean()) for v in modes.values()])
    expect = np.array(MASK_SCHEDULE) + np.array([1, -1, 0, 0]) * MASK_SCHEDULE[1] * 0.5 ** k_g  # a part may be all
    np.testing.assert_allclose(shares, expect, atol=0.03)
    assert not (fp.any(1) & zt.any(1)).any()  # never both the pose and the target hidden
    for bad in ((0.5, 0.5), (0.5, 0.2, 0.2, 0.2), (1.2, -0.2, 0, 0)):
        with pytest.raises(ValueError, match="mask_schedule"):
            check_schedule(bad)


def test_mask_token_hides_the_masked_slots_and_the_unmasked_ae3_has_none():
    cfg = FusionAEConfig(target_latent=6, fingertip_latent=8, latent=5, hidden=(12,), mask_token=True)
    ae = FusionAE(cfg)
    torch.nn.init.normal_(ae.mask, generator=torch.Generator().manual_seed(0))
    z = torch.randn(3, 14, generator=torch.Generator().manual_seed(1))
    mask = torch.zeros(1, 14, dtype=torch.bool)
    mask[:, 6:11] = True
    z2 = z.clone()
    z2[:, 6:11] = 1e3  # the hidden values do not matter
    assert torch.equal(ae.encode(z, mask), ae.encode(z2, mask))
    assert not torch.equal(ae.encode(z), ae.encode(z2))
    plain = FusionAE(FusionAEConfig(target_latent=6, fingertip_latent=8, latent=5, hidden=(12,)))
    assert "mask" not in plain.state_dict()
    with pytest.raises(ValueError, match="mask token"):
        plain.encode(z, mask)


def test_masked_training_has_its_token_and_metrics_and_the_plain_one_not(files):
    gm, side_m = ckpt.load_grammarizer(files["masked"].checkpoint)
    gp, side_p = ckpt.load_grammarizer(files["plain"].checkpoint)
    assert gm.masked and not gp.masked
    assert "ae3.mask" in gm.state_dict() and "ae3.mask" not in gp.state_dict()
    assert not torch.equal(gm.ae3.mask, torch.zeros_like(gm.ae3.mask))  # learned
    m = side_m["metrics"]
    assert m["masked_fingertip_mse"] > 0 and m["masked_fingertip_pose_mse"] > 0
    assert not any(k.startswith("masked") for k in side_p["metrics"])
    assert side_m["training"]["mask_schedule"] == list(MASK_SCHEDULE) and side_p["training"]["mask_schedule"] is None
    import csv

    for row in csv.DictReader(files["masked"].log.open()):  # early stopping follows the unmasked validation loss
        v = {k: float(x) for k, x in row.items()}
        unmasked = sum(v[f"val_{k}"] for k in ("recon", "latent_t", "latent_g", "pose", "head", "quality"))
        assert v["val_loss"] == pytest.approx(unmasked, rel=1e-5) and v["val_masked_recon"] > 0


def test_masked_training_resumes_bit_identically(files, tmp_path):
    from safetensors.torch import load_file

    from grammargrasp.train import AE3Config, train_ae3

    kw = {**files["kw"], "pose_steps": 20, "bank": 16, "mask_schedule": MASK_SCHEDULE}
    full = train_ae3(AE3Config(out=str(tmp_path / "a"), epochs=2, **kw))
    train_ae3(AE3Config(out=str(tmp_path / "b"), epochs=1, **kw))
    resumed = train_ae3(AE3Config(out=str(tmp_path / "b"), epochs=2, **kw), resume=True)
    a, b = load_file(full.checkpoint), load_file(resumed.checkpoint)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


# --- the pad geometry and the STL ----------------------------------------------------------------------


@pytest.mark.parametrize("family", FAMILY_NAMES)
def test_dataset_designs_fit_the_mount_unchanged_and_mesh_watertight(family):
    occ = default_fingertip(family).voxels(16)
    fitted = fit_to_mount(occ)
    assert np.array_equal(fitted, occ)
    mesh, check, holes = printable_mesh(fitted)
    assert check.ok and check.watertight and check.mount_face_flat and check.voxels_match
    assert holes == list(MOUNT_HOLES)
    assert mesh.vertices[:, 1].max() == pytest.approx(MOUNT_Y, abs=1e-12)


def test_fitting_repairs_a_noisy_decoded_grid():
    rng = np.random.default_rng(4)
    prob = default_fingertip("dome").voxels(16).astype(float) * 0.9
    prob += rng.uniform(0, 0.45, prob.shape)  # below the threshold: stays empty
    prob[0, 0, 0] = prob[2, 13, 2] = prob[8, 14, 8] = 0.99  # a floating cell, cells behind the mount plane
    prob[8, 6:8, 8] = 0.2  # a hole inside the pad
    prob[5, 4, 5] = 0.99  # an overhang: a column's front cell ahead of a gap
    occ = fit_to_mount(prob)
    c = cell_centres_1d(FINGERTIP_EXTENT, 16)
    assert not occ[:, c > MOUNT_Y, :].any() and not occ[0, 0, 0]
    filled = occ.any(axis=1)
    first = np.argmax(occ, axis=1)
    j_mount = int(np.searchsorted(c, MOUNT_Y)) - 1
    for i, k in zip(*np.nonzero(filled), strict=True):  # every column solid from its front cell to the mount
        assert occ[i, first[i, k] : j_mount + 1, k].all()
    assert check_printable(printable_mesh(occ)[0], occ).ok
    assert not fit_to_mount(np.zeros((16, 16, 16))).any()
    with pytest.raises(InputError, match="empty"):
        printable_mesh(np.zeros((16, 16, 16), dtype=bool))


# --- the robust objective --------------------------------------------------------------------------------


def _outcome(success: bool, force: float | None):
    return make_outcome(DEFAULT_CONFIG, success=success, lifted_height_m=0.1 if success else 0.0, slip_mm=0.0,
                        rotation_deg=0.0, least_holding_force_N=force, peak_penetration_mm=0.0,
                        failure_reason="" if success else "missed", unstable=False, n_steps=1, wall_time_s=0.0)


def test_one_more_condition_held_outweighs_any_force_saving():
    names = list(CONDITIONS)
    all_held_weak = robust_score({n: _outcome(True, 60.0) for n in names})
    three_held_strong = robust_score({n: _outcome(i > 0, 0.2) for i, n in enumerate(names)})
    assert all_held_weak.objective > three_held_strong.objective
    assert three_held_strong.holding_force_N == DEFAULT_CONFIG.grip_force  # a failed condition: the grip force
    best = robust_score({n: _outcome(True, DEFAULT_CONFIG.force_floor) for n in names})
    assert best.objective == pytest.approx(1 + FORCE_WEIGHT) and best.holding_force_N == DEFAULT_CONFIG.force_floor
    assert FORCE_WEIGHT < 1 / len(CONDITIONS)


def test_conditions_change_what_they_name(files):
    sample = read_target(files["targets"], 0)
    env = Environment.from_vector(sample.environment)
    pad = fingertip_geometry(default_fingertip("flat"))
    scenes = RobustObjective(SimTarget.from_sample(sample), env).scenes(pad)
    nom = scenes["nominal"]
    assert scenes["mass_+50%"].mass_properties.mass == pytest.approx(1.5 * nom.mass_properties.mass, rel=1e-12)
    assert scenes["pad_friction_-30%"].tip.friction == pytest.approx(0.7 * nom.tip.friction)
    assert scenes["humidity_90%"].environment.relative_humidity == 90.0
    assert scenes["humidity_90%"].pad_friction != nom.pad_friction
    assert nom.environment == env


def test_decays_stopped_once_they_cannot_matter_give_the_objective_of_the_full_episodes(files):
    """The grasp dataset's held grasps, each scored under the four conditions with the decays stopped early
    and in full: the same objective, success rate and worst force; a stopped condition's bound lies between
    its own full force and the worst."""
    import h5py

    from grammargrasp.fingertips import load_fingertip

    with h5py.File(files["kw"]["grasps"], "r") as h:
        pair, target, tip = h["pairs/pair"][:], h["pairs/target"][:], h["pairs/fingertip"][:]
        c_pair, pose, ok = h["candidates/pair"][:], h["candidates/pose"][:], h["candidates/success"][:]
    scored = stopped = 0
    for p, t, f in zip(pair, target, tip, strict=True):
        chosen = np.nonzero((c_pair == p) & ok)[0][:2]
        if not len(chosen):
            continue
        sample = read_target(files["targets"], int(t))
        objective = RobustObjective(SimTarget.from_sample(sample), Environment.from_vector(sample.environment))
        pad = fingertip_geometry(load_fingertip(files["fingertips"], int(f)))
        for i in chosen:
            early, full = objective.score(pad, pose[i]), objective.score(pad, pose[i], full=True)
            assert (early.objective, early.success_rate, early.holding_force_N) == (
                full.objective, full.success_rate, full.holding_force_N)
            for name, c in early.conditions.items():
                if c["least_holding_force_N"] is None and c["success"]:
                    stopped += 1
                    own = full.conditions[name]["least_holding_force_N"]
                    assert own <= c["least_holding_force_at_most_N"] <= early.holding_force_N
                else:
                    assert c == full.conditions[name]
            scored += 1
        if scored >= 12:
            break
    assert scored >= 12 and stopped > 0


# --- design, its files and the reload ---------------------------------------------------------------------


def test_design_needs_the_masked_ae3(files):
    gz, _ = ckpt.load_grammarizer(files["plain"].checkpoint)
    with pytest.raises(InputError, match="masked"):
        design_part(read_target(files["targets"], 0), gz, config=DesignConfig(budget=1), progress=False)


def test_design_is_deterministic_and_starts_from_the_proposal(files, designed):
    r = designed["result"]
    again = design_part(designed["sample"], designed["gz"], designed["env"], DesignConfig(budget=3), progress=False)
    assert again.objectives == r.objectives and np.array_equal(again.best.pose, r.best.pose)
    assert np.array_equal(again.best.occupancy, r.best.occupancy)
    assert r.first.index == 0 and r.candidates == 3 and r.episodes == 3 * len(CONDITIONS)
    assert r.best.score.objective == max(r.objectives)


def test_family_starts_open_the_search_and_the_explorer_sets_out_from_the_best(files, designed):
    from grammargrasp.design.search import family_starts

    gz, sample, env = designed["gz"], designed["sample"], designed["env"]
    fam = family_starts(gz, sample, env)
    names = [n for n, _ in fam]
    # ridged and knurled voxelize as flat at 16^3, so they encode as flat does and are left out
    distinct = {default_fingertip(n).voxels(16).tobytes() for n in FAMILY_NAMES}
    assert names[0] == "flat" and len(names) == len(distinct) == 6 and "ridged" not in names
    assert all(z.shape == (gz.latent,) for _, z in fam) and len({z.tobytes() for _, z in fam}) == len(fam)
    budget = 1 + len(fam) + 2
    r = design_part(sample, gz, env, DesignConfig(budget=budget, starts="families"), progress=False)
    starts = r.objectives[: 1 + len(fam)]
    assert starts[0] == designed["result"].objectives[0]  # the proposal first, as with starts=proposal
    assert r.start == (["proposal", *names])[int(np.argmax(starts))]
    assert r.candidates == budget and r.best.score.objective == max(r.objectives)
    again = design_part(sample, gz, env, DesignConfig(budget=budget, starts="families"), progress=False)
    assert again.objectives == r.objectives and again.start == r.start
    assert r.summary()["start"] == r.start and designed["result"].start == "proposal"
    with pytest.raises(InputError, match="unknown start"):
        DesignConfig(starts="best")


def test_both_starts_split_the_search_between_the_proposal_and_the_best_family(files, designed):
    from grammargrasp.design.search import family_starts

    gz, sample, env = designed["gz"], designed["sample"], designed["env"]
    names = [n for n, _ in family_starts(gz, sample, env)]
    k = 1 + len(names)
    budget = k + 5  # the proposal's branch gets 3 (the odd one), the family's 2
    r = design_part(sample, gz, env, DesignConfig(budget=budget, starts="both"), progress=False)
    fam = design_part(sample, gz, env, DesignConfig(budget=k, starts="families"), progress=False)
    assert r.objectives[:k] == fam.objectives  # the same starts, simulated first
    assert r.start == "proposal+" + names[int(np.argmax(fam.objectives[1:]))]
    # the first branch is the proposal's own search: the candidates a starts=proposal run makes first
    alone = design_part(sample, gz, env, DesignConfig(budget=1 + 3), progress=False)
    assert r.objectives[k : k + 3] == alone.objectives[1:]
    assert r.candidates == budget and r.best.score.objective == max(r.objectives)
    again = design_part(sample, gz, env, DesignConfig(budget=budget, starts="both"), progress=False)
    assert again.objectives == r.objectives and again.start == r.start


def test_written_stl_is_watertight_and_reloads_to_the_same_outcome(designed):
    import trimesh

    from grammargrasp.commands.grasp import grasp

    rec, out = designed["record"], designed["out"]
    mesh = trimesh.load(out / "design.stl", force="mesh")
    assert mesh.is_watertight and mesh.volume > 0
    assert mesh.bounds[1][1] == pytest.approx(MOUNT_Y * 1000, abs=1e-3)  # millimetres, mount plane at +10 mm
    assert all(rec["print_check"][k] for k in ("watertight", "mount_face_flat", "voxels_match"))
    saved = json.loads((out / "design.json").read_text())
    assert saved["objective"] == rec["objective"] and saved["stl_units"] == "mm"
    pose = ",".join(repr(float(v)) for v in designed["result"].best.pose)
    assert pose in rec["reload"]
    again = grasp(f"{designed['sample'].source}", str(out / "design.stl"), pose)
    conditions = designed["result"].best.score.conditions  # the best is reported from full episodes
    assert all(c["least_holding_force_N"] is not None for c in conditions.values() if c["success"])
    nominal = conditions["nominal"]
    assert again["success"] == nominal["success"]
    assert again["least_holding_force_N"] == nominal["least_holding_force_N"]
    assert again["quality"] == nominal["quality"]


def test_mesh_fingertips_load_in_mm_and_outside_the_frame_are_refused(tmp_path):
    from grammargrasp.fingertips import resolve_fingertip
    from grammargrasp.io import write_mesh
    from grammargrasp.sim import box_mesh

    def box_at(y_mm: float, name: str):  # a 20 x 10 x 20 mm block centred at y_mm, written in millimetres
        m = np.diag([1e3, 1e3, 1e3, 1.0])
        m[1, 3] = y_mm
        write_mesh(tmp_path / name, box_mesh((0.02, 0.01, 0.02)).transformed(m))
        return str(tmp_path / name)

    tip = resolve_fingertip(box_at(5.0, "pad.stl"))  # y from 0 to 10 mm: a flat pad on the mount
    assert tip.voxels(16).sum() == 8 * 4 * 8 and tip.mesh.bounds[1][1] == pytest.approx(MOUNT_Y)
    with pytest.raises(InputError, match="mount plane"):
        resolve_fingertip(box_at(12.0, "behind.stl"))


def test_fixed_pad_baseline_uses_the_same_objective(files):
    gz, _ = ckpt.load_grammarizer(files["masked"].checkpoint)
    sample = read_target(files["targets"], 0)
    r = explore_pad(sample, default_fingertip("v_groove"), gz, config=DesignConfig(budget=2), progress=False)
    assert r.candidates == 2 and r.episodes == 2 * len(CONDITIONS)
    assert np.array_equal(r.first.pose, r.start_pose)


FRESH_PAD_SEARCH = """
import json, sys
from grammargrasp import checkpoint as ckpt
from grammargrasp.design.search import DesignConfig, explore_pad
from grammargrasp.fingertips import default_fingertip
from grammargrasp.io import read_target
gz, _ = ckpt.load_grammarizer(sys.argv[1])
r = explore_pad(read_target(sys.argv[2], 0), default_fingertip("concave_cylinder"), gz,
                config=DesignConfig(budget=6), progress=False)
print(json.dumps({"objectives": r.objectives, "pose": [float(v) for v in r.best.pose]}))
"""


def test_a_pad_search_gives_the_same_figures_whatever_ran_before_it_in_the_process(files, designed):
    """design-compare runs the design and then the families' searches in one worker process: a family's
    figures must not depend on that history (compiled scenes and simulator state are per search)."""
    import subprocess
    import sys

    gz, sample, env = designed["gz"], designed["sample"], designed["env"]
    design_part(sample, gz, env, DesignConfig(budget=9, starts="both"), progress=False)
    here = explore_pad(sample, default_fingertip("concave_cylinder"), gz, config=DesignConfig(budget=6),
                       progress=False)
    p = subprocess.run([sys.executable, "-c", FRESH_PAD_SEARCH, str(files["masked"].checkpoint),
                        str(files["targets"])], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    fresh = json.loads(p.stdout.strip().splitlines()[-1])
    assert fresh["objectives"] == here.objectives and fresh["pose"] == [float(v) for v in here.best.pose]


def test_compare_at_equal_episodes_gives_the_design_its_own_budget(files):
    """--design-budget: the design searches its own number of candidates, the families and the random design
    keep --budget, the records say so and the report names both budgets."""
    from grammargrasp.design.compare import CompareConfig, compare_part, report_markdown, summarize

    w = str(files["masked"].checkpoint)
    cfg = CompareConfig(str(files["targets"]), str(files["fingertips"]), w, "val", design=DesignConfig(budget=1),
                        design_budget=3)
    assert cfg.design_search.budget == 3 and cfg.design.budget == 1 and cfg.to_json()["design_budget"] == 3
    assert "design_budget" not in CompareConfig(str(files["targets"]), str(files["fingertips"]), w).to_json()
    rec, _ = compare_part((cfg, 0, 0))
    assert rec["graspable"]
    assert rec["design"]["candidates"] == 3 and rec["random"]["candidates"] == 1
    assert {f["candidates"] for f in rec["families"].values()} == {1}
    s = summarize([rec])
    assert s["mean_candidates"] == {"design": 3.0, "family": 1.0}
    assert "the design searched 3 candidates per part" in report_markdown(s)
    same, _ = compare_part((CompareConfig(str(files["targets"]), str(files["fingertips"]), w, "val",
                                          design=DesignConfig(budget=1)), 0, 0))
    assert "mean_candidates" not in summarize([same]) and "Budgets differ" not in report_markdown(summarize([same]))
    with pytest.raises(InputError, match="design-budget"):
        CompareConfig(str(files["targets"]), str(files["fingertips"]), w, design_budget=0)


@pytest.mark.slow
def test_design_cli_writes_files_that_grasp_reloads_and_compare_resumes(files, tmp_path):
    from conftest import run_cli

    w = str(files["masked"].checkpoint)
    target = f"{files['targets']}:1"
    proc = run_cli("design", "--target", target, "--budget", "2", "--weights", w, "--out", str(tmp_path / "d"))
    assert proc.returncode == 0, proc.stderr
    assert "best design" in proc.stdout and "grasp with it" in proc.stdout
    for name in ("design.stl", "design.json", "design.png", "grasp.png", "candidates.jsonl"):
        assert (tmp_path / "d" / name).is_file(), name
    rec = json.loads((tmp_path / "d" / "design.json").read_text())
    assert rec["reloaded_success"] == rec["conditions"]["nominal"]["success"]
    pose = rec["reload"].split("--pose ")[1].split()[0]
    again = run_cli("grasp", "--target", target, "--fingertip", str(tmp_path / "d" / "design.stl"), "--pose", pose,
                    "--json", str(tmp_path / "g.json"))
    assert again.returncode == 0, again.stderr
    g = json.loads((tmp_path / "g.json").read_text())
    assert g["success"] == rec["conditions"]["nominal"]["success"]
    assert g["least_holding_force_N"] == rec["conditions"]["nominal"]["least_holding_force_N"]

    bad = run_cli("design", "--target", target, "--weights", str(files["plain"].checkpoint),
                  "--out", str(tmp_path / "x"))
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "masked" in bad.stderr
    assert not (tmp_path / "x").exists()  # refused before anything is written

    args = ("design-compare", "--targets", str(files["targets"]), "--fingertips", str(files["fingertips"]),
            "--weights", w, "--split", "val", "--parts", "1", "--budget", "1", "--workers", "1",
            "--out", str(tmp_path / "c"))
    first = run_cli(*args)
    assert first.returncode == 0, first.stderr
    records = (tmp_path / "c" / "records.jsonl").read_text()
    assert len(records.splitlines()) == 1 and (tmp_path / "c" / "compare.md").is_file()
    r = json.loads(records)
    assert set(r["families"]) == set(FAMILY_NAMES) and r["best_family"] in FAMILY_NAMES
    again = run_cli(*args)  # resumed: nothing left to run, the same records
    assert again.returncode == 0 and (tmp_path / "c" / "records.jsonl").read_text() == records
    other = run_cli(*args[:-2], "--seed", "1", "--out", str(tmp_path / "c"))
    assert other.returncode == 2 and "other settings" in other.stderr
    two = [a if a != "1" or args[i - 1] != "--parts" else "2" for i, a in enumerate(args[:-1])]
    serial = run_cli(*two, str(tmp_path / "s"))
    both = run_cli(*[a if args[i - 1] != "--workers" else "2" for i, a in enumerate(two)], str(tmp_path / "p"))
    assert serial.returncode == 0 and both.returncode == 0, both.stderr
    written = (tmp_path / "p" / "records.jsonl").read_text()
    assert written == (tmp_path / "s" / "records.jsonl").read_text() and len(written.splitlines()) == 2
    from grammargrasp.design.compare import read_records, report

    report(read_records(tmp_path / "p" / "records.jsonl"), tmp_path / "r")  # the report rebuilds from the file
    assert (tmp_path / "r" / "compare.md").read_text() == (tmp_path / "p" / "compare.md").read_text()


def test_the_design_command_defaults_to_the_setting_its_comparison_measured():
    """`design` (and `bench design`) run registry.DESIGN_BUDGET candidates from DESIGN_START unless told; the
    API's DesignConfig() and design-compare keep the plain search, so earlier records' commands still hold."""
    from grammargrasp.cli import build_parser
    from grammargrasp.registry import DESIGN_BUDGET, DESIGN_START

    parser = build_parser()
    args = parser.parse_args(["design", "--target", "part.stl", "--units", "mm"])
    assert (args.budget, args.starts) == (DESIGN_BUDGET, DESIGN_START) == (320, "both")
    bench = parser.parse_args(["bench", "design", "--targets", "t.h5", "--fingertips", "f.h5"])
    assert (bench.budget, bench.starts) == (DESIGN_BUDGET, DESIGN_START)
    compare = parser.parse_args(["design-compare", "--targets", "t.h5", "--fingertips", "f.h5"])
    assert (compare.budget, compare.starts, compare.design_budget) == (40, "proposal", None)
    assert (DesignConfig().budget, DesignConfig().starts) == (40, "proposal")
    quick = parser.parse_args(["design", "--target", "part.stl", "--units", "mm", "--budget", "40", "--starts",
                               "proposal"])
    assert (quick.budget, quick.starts) == (40, "proposal")
    from grammargrasp.design.compare import CompareConfig
    from grammargrasp.registry import DESIGN_WEIGHTS

    assert args.weights == bench.weights == compare.weights == DESIGN_WEIGHTS == "masked-frozen"
    assert CompareConfig(targets="t.h5", fingertips="f.h5").weights == DESIGN_WEIGHTS


def test_the_shipped_design_weights_are_grasp_aware_exactly_plus_a_mask_token():
    """`masked-frozen` (design's default) keeps the issue's 2-point rule by construction: every tensor but the
    token is `grasp-aware`'s bit for bit, its sidecar names that checkpoint by SHA-256, and it loads masked."""
    from safetensors.torch import load_file

    from grammargrasp import weights
    from grammargrasp.registry import DESIGN_WEIGHTS

    frozen, base = weights.shipped_weights(DESIGN_WEIGHTS), weights.shipped_weights("grasp-aware")
    own, theirs = load_file(str(frozen)), load_file(str(base))
    token = own.pop("ae3.mask")
    assert own.keys() == theirs.keys() and all(torch.equal(own[k], theirs[k]) for k in own)
    side, base_side = (json.loads(p.with_suffix(".json").read_text()) for p in (frozen, base))
    assert side["mask_from"]["weights_sha256"] == base_side["weights_sha256"]
    assert side["normalisation"] == base_side["normalisation"]
    assert token.abs().sum() > 0 and "masked_fingertip_mse" in side["metrics"]
    gz, _ = ckpt.load_grammarizer(frozen)
    assert gz.masked and torch.equal(gz.ae3.mask.detach(), token)


def test_the_shipped_frozen_token_is_the_one_the_validation_runs_used():
    """The validation record's weights (docs/data/ae3-mask-from/token) were written before AE3's architecture
    gained `mask_encoder` (false here): with that field left out of the file's metadata, the shipped tensors
    give the record's SHA-256 exactly, so `masked-frozen` is bit for bit the token measured on validation."""
    import hashlib

    from safetensors import safe_open
    from safetensors.torch import load_file
    from safetensors.torch import save as st_save

    from grammargrasp import weights
    from grammargrasp.checkpoint import canonical

    path = weights.shipped_weights("masked-frozen")
    with safe_open(str(path), "pt") as f:
        meta = f.metadata()
    arch = json.loads(meta["architecture"])
    assert arch["ae3"].pop("mask_encoder") is False
    old = canonical(st_save(load_file(str(path)), metadata={**meta, "architecture": json.dumps(arch, sort_keys=True)}))
    record = json.loads((Path(__file__).parents[1] / "docs/data/ae3-mask-from/token/ae3.json").read_text())
    assert hashlib.sha256(old).hexdigest() == record["weights_sha256"]


def test_bench_design_times_the_setting_it_is_given(files):
    from grammargrasp.commands.bench_design import bench_design

    w = str(files["masked"].checkpoint)
    r = bench_design(str(files["targets"]), str(files["fingertips"]), w, "val", parts=1, budget=2, starts="proposal")
    assert (r["budget"], r["starts"], len(r["samples"]), len(r["seconds_per_part"])) == (2, "proposal", 1, 1)
    assert r["episodes_per_s"] > 0 and r["max_seconds_per_part"] == r["seconds_per_part"][0]


def test_bench_scenes_times_both_ways_on_the_same_pads_and_checks_they_build_the_same_models(files):
    from grammargrasp.commands.bench_scenes import bench_scenes

    r = bench_scenes(str(files["targets"]), str(files["fingertips"]), sample=0, pads=3, repeats=2)
    assert (r["pads"], r["conditions"], r["repeats"]) == (3, len(CONDITIONS), 2)
    assert all(len(v) == 2 and min(v) > 0 for v in r["seconds_per_pad"].values()) and r["speedup"] > 0


def test_a_mask_token_on_a_trained_ae3_leaves_every_unmasked_output_as_it_was(files, tmp_path):
    """train ae3 --mask-from: only the token is learnt; encoder, decoder, head and the autoencoders are the
    checkpoint's bit for bit, so the unmasked metrics are its own; a masked encoding now uses the token."""
    from grammargrasp.train import AE3Config, train_ae3

    kw = {k: files["kw"][k] for k in ("data", "fingertips", "grasps", "batch_size", "threads", "bank")}
    base, base_side = ckpt.load_grammarizer(files["plain"].checkpoint)
    r = train_ae3(AE3Config(out=str(tmp_path / "tok"), epochs=3, lr=0.05, mask_schedule=MASK_SCHEDULE,
                            mask_from=str(files["plain"].checkpoint), **kw))
    gz, side = ckpt.load_grammarizer(r.checkpoint)
    own = dict(gz.state_dict())
    token = own.pop("ae3.mask")
    assert token.abs().sum() > 0 and token.numel() == gz.ae3.config.target_latent + gz.ae3.config.fingertip_latent
    theirs = base.state_dict()
    assert own.keys() == theirs.keys() and all(torch.equal(own[k], theirs[k]) for k in own)
    assert side["mask_from"]["weights_sha256"] == base_side["weights_sha256"]
    assert side["normalisation"] == base_side["normalisation"]
    for key in ("head_auc", "pose_error_mm", "latent_mse", "random_pose_error_mm"):
        assert side["metrics"][key] == base_side["metrics"][key], key
    assert "masked_fingertip_mse" in side["metrics"]
    hide = torch.zeros(1, token.numel(), dtype=torch.bool)
    hide[0, gz.ae3.config.target_latent:] = True
    z = torch.randn(4, token.numel())
    assert not torch.equal(gz.ae3.encode(z, hide), gz.ae3.encode(z))
    with pytest.raises(InputError, match="mask token already"):
        train_ae3(AE3Config(out=str(tmp_path / "x"), epochs=1, mask_schedule=MASK_SCHEDULE,
                            mask_from=str(files["masked"].checkpoint), **kw))
    with pytest.raises(ValueError, match="leave out --latent"):
        AE3Config(out=str(tmp_path / "x"), mask_schedule=MASK_SCHEDULE, mask_from="m", latent=4, **kw)


def test_a_masked_encoder_beside_a_trained_ae3_keeps_the_unmasked_path(files, tmp_path):
    """--mask-from with --mask-encoder: a second encoder for masked inputs is learnt (it starts as the first and
    moves), the first encoder, the decoder and the head stay the checkpoint's bit for bit; the checkpoint reloads."""
    from grammargrasp.train import AE3Config, train_ae3

    kw = {k: files["kw"][k] for k in ("data", "fingertips", "grasps", "batch_size", "threads", "bank")}
    base, _ = ckpt.load_grammarizer(files["plain"].checkpoint)
    r = train_ae3(AE3Config(out=str(tmp_path / "enc"), epochs=2, mask_schedule=MASK_SCHEDULE, mask_encoder=True,
                            mask_from=str(files["plain"].checkpoint), **kw))
    gz, side = ckpt.load_grammarizer(r.checkpoint)
    assert side["architecture"]["ae3"]["mask_encoder"] is True
    own, theirs = gz.state_dict(), base.state_dict()
    assert all(torch.equal(own[k], v) for k, v in theirs.items())
    added = sorted(set(own) - set(theirs))
    assert added[0] == "ae3.mask" and all(k.startswith("ae3.masked_encoder.") for k in added[1:])
    moved = [k for k in added[1:] if not torch.equal(own[k], own[k.replace("masked_encoder", "encoder")])]
    assert moved  # the masked path learnt something of its own
    m = gz.ae3.config.target_latent + gz.ae3.config.fingertip_latent
    z, none = torch.randn(3, m), torch.zeros(1, m, dtype=torch.bool)
    assert torch.equal(gz.ae3.encode(z), base.ae3.encode(z))
    assert not torch.equal(gz.ae3.encode(z, none), gz.ae3.encode(z))  # a mask given: the masked path
    with pytest.raises(ValueError, match="give --mask-from"):
        AE3Config(out=str(tmp_path / "x"), mask_schedule=MASK_SCHEDULE, mask_encoder=True, **kw)


def test_the_masked_recipe_held_to_a_trained_ae3_starts_there_and_logs_what_it_keeps(files, tmp_path):
    """--mask-from with --mask-distil: AE3 and the head start as the checkpoint's and learn (the whole masked
    recipe), the autoencoders stay frozen and the keep term is logged beside the masked terms."""
    from grammargrasp.train import AE3Config, train_ae3

    kw = {k: files["kw"][k] for k in ("data", "fingertips", "grasps", "batch_size", "threads", "bank")}
    base, _ = ckpt.load_grammarizer(files["plain"].checkpoint)
    cfg = dict(epochs=2, patience=5, mask_schedule=MASK_SCHEDULE, mask_distil=1.0,
               mask_from=str(files["plain"].checkpoint), **kw)
    r = train_ae3(AE3Config(out=str(tmp_path / "dis"), **cfg))
    gz, side = ckpt.load_grammarizer(r.checkpoint)
    assert side["mask_from"]["distil"] == 1.0 and gz.ae3.config.mask_token
    own, theirs = gz.state_dict(), base.state_dict()
    assert all(torch.equal(own[k], theirs[k]) for k in theirs if k.startswith(("ae1.", "ae2.")))
    assert any(not torch.equal(own[k], theirs[k]) for k in theirs if k.startswith("ae3.encoder"))
    header = (tmp_path / "dis" / "log.csv").read_text().splitlines()[0].split(",")
    assert "train_keep" in header and "val_keep" in header and "train_masked_recon" in header
    with pytest.raises(ValueError, match="give --mask-from"):
        AE3Config(out=str(tmp_path / "x"), mask_schedule=MASK_SCHEDULE, mask_distil=1.0, **kw)
    with pytest.raises(InputError, match="leave out --mask-encoder"):
        train_ae3(AE3Config(out=str(tmp_path / "y"), mask_encoder=True, **cfg))


def _record(sample: int, design: tuple[float, float], family: tuple[float, float], split: str = "val") -> dict:
    """A comparison record with the fields `compare.paired` reads: (objective, worst force) of the design and of
    the best family."""
    return {"sample": sample, "graspable": True, "class": "chamfer", "best_family": "flat",
            "settings": {"split": split, "weights": "w"},
            "design": {"objective": design[0], "holding_force_N": design[1]},
            "families": {"flat": {"objective": family[0], "holding_force_N": family[1]}}}


def test_sign_test_is_the_exact_binomial_tail():
    from math import comb

    from grammargrasp.design.compare import sign_test

    assert sign_test(0, 0) == 1.0 and sign_test(5, 5) == 1.0
    assert sign_test(6, 0) == pytest.approx(2 / 64) and sign_test(0, 6) == sign_test(6, 0)
    assert sign_test(9, 3) == pytest.approx(2 * sum(comb(12, i) for i in range(4)) / 2 ** 12)  # 0.146
    assert sign_test(10, 0) < 0.05 < sign_test(8, 2)


def test_paired_runs_count_each_part_once_and_keep_to_the_shared_graspable_parts():
    from grammargrasp.design.compare import paired, versus_markdown

    a = [_record(i, (1.2, 1.0), (1.1, 2.0)) for i in range(6)] + [_record(9, (1.0, 9.0), (1.0, 9.0))]
    b = [_record(i, (1.1, 2.0), (1.1, 2.0)) for i in range(4)] + [_record(4, (1.3, 0.5), (1.1, 2.0)),
                                                                   _record(5, (1.2, 1.0), (1.1, 2.0))]
    b.append({**_record(7, (1.0, 1.0), (1.0, 1.0)), "graspable": False})
    v = paired(a, b)
    assert (v["parts"], v["only_a"], v["only_b"]) == (6, 1, 0)  # sample 9 is A's alone, 7 is not graspable
    assert v["higher_objective"] == {"a": 4, "b": 1, "equal": 1, "sign_test_p": pytest.approx(0.375)}
    assert v["lower_force"] == {"a": 4, "b": 1, "equal": 1, "sign_test_p": pytest.approx(0.375)}
    assert v["force_saving_a_vs_b"]["value"] == pytest.approx(1 - 6.0 / 9.5)  # A's forces 6 x 1 N, B's 4 x 2 + 0.5 + 1
    assert v["runs"]["a"]["beats_best_family"] == 6 and v["runs"]["b"]["beats_best_family"] == 2
    md = versus_markdown(v, ("masked", "token"))
    assert "| design beats its best family | 6 of 6 | 2 of 6 |" in md and "sign test p = 0.38" in md
    with pytest.raises(InputError, match="different splits"):
        paired(a, [_record(0, (1.0, 1.0), (1.0, 1.0), split="test")])
    with pytest.raises(InputError, match="share no graspable part"):
        paired(a[:1], b[1:2])
