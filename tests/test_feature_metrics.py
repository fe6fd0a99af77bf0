"""Issue 10: metrics that see the machined feature (feature IoU, bounding-box-fill baseline, linear probe),
AE1/AE2 evaluated from an AE3 checkpoint, and the training range stored with the weights."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from conftest import run_cli, tiny_datasets

from grammargrasp import checkpoint as ckpt
from grammargrasp import training_range as tr
from grammargrasp.feature_metrics import bbox_fill, feature_iou, linear_probe, stock_voxels
from grammargrasp.metrics import STOCK_BBOX, STOCK_EXACT, evaluate_checkpoint, sample_stock
from grammargrasp.rotations import quat_to_matrix
from grammargrasp.targets import (
    CUBE_ROTATIONS,
    TargetConfig,
    generate_targets,
    poses_by_size,
    sample_augmentation,
    sample_part,
)
from grammargrasp.train import load_targets, split_by_group
from grammargrasp.train.data import load_target_extras
from grammargrasp.weights import DEFAULT

torch.set_num_threads(1)
TINY = dict(channels=(2, 4, 4), hidden=16, batch_size=8, threads=1)
IDENTITY = (np.array([[1.0, 0, 0, 0]]), np.ones(1), np.zeros((1, 3)))


def test_stock_of_an_unrotated_cube_known_answer() -> None:
    # 60 mm cube in a 120 mm, 16^3 grid: cell centres at +-3.75, 11.25, 18.75, 26.25 mm lie inside -> 8^3 cells
    s = stock_voxels(np.array([0.06]), *IDENTITY, 16, 0.12)
    assert s.shape == (1, 16, 16, 16) and s.sum() == 512 and s[0, 4:12, 4:12, 4:12].all()


def test_bbox_fill_and_feature_iou_known_answers() -> None:
    part = np.zeros((1, 8, 8, 8), dtype=bool)
    part[0, 1, 1, 1] = part[0, 3, 2, 1] = True
    box = bbox_fill(part)
    assert box.sum() == 3 * 2 * 1 and box[0, 1:4, 1:3, 1].all()
    assert not bbox_fill(np.zeros((1, 4, 4, 4))).any()

    stock = torch.zeros(3, 4, 4, 4, dtype=torch.bool)
    stock[:, :2, :2, :2] = True  # a 2^3 stock
    part = stock.clone()
    part[:2, 0, 0, :] = False  # samples 0, 1: a 2-cell feature; sample 2: none
    pred = torch.stack([part[0], stock[1], stock[2]])  # perfect / forgets the feature / no feature
    f = feature_iou(pred, part, stock)
    assert f[0] == 1.0 and f[1] == 0.0 and torch.isnan(f[2])
    half = part[0].clone()
    half[0, 0, 0] = True  # refills one of the two removed cells
    assert feature_iou(half[None], part[:1], stock[:1])[0] == pytest.approx(0.5)


def test_linear_probe_separates_separable_classes_and_is_deterministic() -> None:
    rng = np.random.default_rng(4)
    centres = rng.normal(0, 5, (4, 6))
    y = rng.integers(0, 4, 400)
    z = torch.from_numpy(centres[y] + rng.normal(0, 0.3, (400, 6)))
    a = linear_probe(z[:300], y[:300], z[300:], y[300:], 24)
    assert a["probe_class_accuracy"] == 1.0 and a["probe_train_samples"] == 300
    assert linear_probe(z[:300], y[:300], z[300:], y[300:], 24) == a
    noise = linear_probe(torch.from_numpy(rng.normal(size=(400, 6))), y[:400] * 0 + rng.integers(0, 4, 400),
                         torch.from_numpy(rng.normal(size=(100, 6))), rng.integers(0, 4, 100), 24)
    assert noise["probe_class_accuracy"] < 0.5  # nothing to find: about chance (0.25)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict:
    from grammargrasp.train import AE1Config, AE2Config, AE3Config, train_ae1, train_ae2, train_ae3

    d = tmp_path_factory.mktemp("i10")
    data = tiny_datasets(d, parts=40, samples=80, designs=10, poses=2, seed=5)
    t, f = str(data["targets"]), str(data["fingertips"])
    r1 = train_ae1(AE1Config(data=t, out=str(d / "ae1"), epochs=1, latent=6, **TINY))
    r2 = train_ae2(AE2Config(data=f, out=str(d / "ae2"), epochs=1, latent=8, pose_latent=3, **TINY))
    r3 = train_ae3(AE3Config(data=t, fingertips=f, ae1=str(r1.checkpoint), ae2=str(r2.checkpoint),
                             out=str(d / "ae3"), epochs=1, latent=5, hidden=(12,), batch_size=8, threads=1))
    return {**data, "ae1": r1.checkpoint, "ae2": r2.checkpoint, "ae3": r3.checkpoint}


def test_generated_stock_holds_every_part_voxel_and_the_features(runs: dict) -> None:
    tg, ex = load_targets(runs["targets"]), load_target_extras(runs["targets"])
    rows = np.arange(len(tg))
    stock, source = sample_stock(ex, rows, tg.voxels, tg.grid_n)
    part = tg.voxels.bool()
    assert source == STOCK_EXACT
    assert not (part & ~stock).any()  # the generator's part lies inside its stock, cell for cell
    assert (stock & ~part).flatten(1).any(1).float().mean() > 0.5  # most features show at 16^3


def test_stock_falls_back_to_the_voxel_bounding_box(runs: dict) -> None:
    tg, ex = load_targets(runs["targets"]), load_target_extras(runs["targets"])
    no_stock = type(ex)(ex.label, np.full(len(tg), np.nan), ex.rotation, ex.scale, ex.translation, ex.extent)
    stock, source = sample_stock(no_stock, np.arange(4), tg.voxels[:4], tg.grid_n)
    assert source == STOCK_BBOX and torch.equal(stock, torch.from_numpy(bbox_fill(tg.voxels[:4].numpy())))


def test_evaluate_ae1_reports_the_feature_metrics(runs: dict) -> None:
    m = evaluate_checkpoint("ae1", runs["ae1"], runs["targets"], split="test")
    for k in ("feature_iou", "bbox_fill_iou", "iou_above_bbox_fill", "bbox_fill_feature_iou", "probe_class_accuracy",
              "probe_constant_accuracy"):
        assert np.isfinite(m[k]), k
    assert 0 <= m["feature_iou"] <= 1 and 0 < m["bbox_fill_iou"] <= 1
    assert m["iou_above_bbox_fill"] == pytest.approx(m["iou"] - m["bbox_fill_iou"])
    assert m["feature_stock"] == STOCK_EXACT and m["feature_samples"] <= m["n_samples"]
    side = json.loads(runs["ae1"].with_suffix(".json").read_text())["training"]
    n_train = len(split_by_group(load_targets(runs["targets"]).part_index, side["val_fraction"], side["test_fraction"],
                                 side["split_seed"])["train"])
    assert m["probe_train_samples"] == n_train
    assert "probe_class_accuracy" not in evaluate_checkpoint("ae1", runs["ae1"], runs["targets"], split="all")


def test_evaluate_ae3_reports_end_to_end_feature_metrics(runs: dict) -> None:
    m = evaluate_checkpoint("ae3", runs["ae3"], runs["targets"], runs["fingertips"], split="test")
    for k in ("target_feature_iou", "target_bbox_fill_iou", "target_iou_above_bbox_fill", "z_c_probe_class_accuracy"):
        assert np.isfinite(m[k]), k
    a = evaluate_checkpoint("ae3", runs["ae3"], runs["targets"], runs["fingertips"], split="test")
    assert a == m  # same checkpoint, data and split -> the same figures


def test_a_linear_code_as_wide_as_the_data_s_rank_is_exact_and_a_narrower_one_is_not() -> None:
    """The linear bound beside AE3's latent accuracy: z_GT that spans 5 dimensions of 12 (plus an offset)
    comes back exactly from 5 principal components, not from 3; 5 components hold all the variance."""
    from grammargrasp.metrics import linear_code_bound

    g = torch.Generator().manual_seed(0)
    basis = torch.randn(5, 12, generator=g, dtype=torch.float64)
    make = lambda n: (torch.randn(n, 5, generator=g, dtype=torch.float64) @ basis + 3.0).float()  # noqa: E731
    train, held = make(400), make(100)
    mean, std = train.mean(0), train.std(0)
    exact = linear_code_bound(train, held, mean, std, 5, sizes=(3, 5, 12))
    assert exact["linear_latent_accuracy"] == pytest.approx(1.0) and exact["linear_latent_mse"] < 1e-9
    assert exact["z_gt_components_99"] == 5 and exact["z_gt_components_999"] == 5
    assert exact["linear_latent_accuracy_by_size"]["3"] < 0.9 and exact["linear_latent_accuracy_by_size"]["12"] == 1.0
    narrow = linear_code_bound(train, held, mean, std, 3)
    assert narrow["linear_latent_mse"] > 0.01 and narrow["linear_latent_accuracy"] < exact["linear_latent_accuracy"]


def test_evaluate_ae3_reports_the_linear_code_of_its_width(runs: dict) -> None:
    from grammargrasp.checkpoint import load_grammarizer

    m = evaluate_checkpoint("ae3", runs["ae3"], runs["targets"], runs["fingertips"], split="val")
    gz, _ = load_grammarizer(runs["ae3"])
    width = gz.ae3.config.target_latent + gz.ae3.config.fingertip_latent
    assert 0 < m["linear_latent_accuracy"] <= 1 and 1 <= m["z_gt_components_99"] <= m["z_gt_components_999"] <= width
    assert m["linear_fit_pairs"] <= 20_000 and "linear_latent_accuracy" not in evaluate_checkpoint(
        "ae3", runs["ae3"], runs["targets"], runs["fingertips"], split="all")


@pytest.mark.parametrize("kind", ["ae1", "ae2", "ae3"])
def test_evaluate_takes_each_models_run_folder(kind: str, runs: dict) -> None:
    """`reproduce` passes run folders: AE2's folder has no ae1.json, which evaluate once looked for."""
    data = runs["fingertips"] if kind == "ae2" else runs["targets"]
    tips = runs["fingertips"] if kind == "ae3" else None
    folder = Path(runs[kind]).parent
    assert not (folder / "ae1.json").exists() or kind == "ae1"
    assert evaluate_checkpoint(kind, folder, data, tips, split="test") == \
        evaluate_checkpoint(kind, runs[kind], data, tips, split="test")


@pytest.mark.parametrize("kind", ["ae1", "ae2"])
def test_evaluate_ae1_ae2_from_an_ae3_checkpoint(kind: str, runs: dict, tmp_path: Path) -> None:
    """The AE3 checkpoint holds AE1 and AE2 bit for bit and the same split: the same figures as their own."""
    data = runs["fingertips"] if kind == "ae2" else runs["targets"]
    own = evaluate_checkpoint(kind, runs[kind], data, split="test")
    assert evaluate_checkpoint(kind, runs["ae3"], data, split="test") == own
    proc = run_cli("evaluate", kind, "--checkpoint", str(runs["ae3"]), "--data", str(data), "--json",
                   str(tmp_path / "m.json"))
    assert proc.returncode == 0, proc.stderr
    assert json.loads((tmp_path / "m.json").read_text())["iou"] == pytest.approx(own["iou"], abs=0)
    if kind == "ae1":
        assert "feature_iou" in proc.stdout and "bbox_fill_iou" in proc.stdout and "probe_class_accuracy" in proc.stdout


def test_evaluate_ae1_takes_a_shipped_name(runs: dict) -> None:
    from grammargrasp.weights import SHIPPED

    by_name = evaluate_checkpoint("ae1", "every-size", runs["targets"], split="test")
    assert by_name == evaluate_checkpoint("ae1", SHIPPED, runs["targets"], split="test")  # the default
    assert by_name["n_samples"] > 0 and np.isfinite(by_name["feature_iou"])


def test_training_range_is_stored_and_measured_on_the_train_split(runs: dict) -> None:
    tg = load_targets(runs["targets"])
    ex = load_target_extras(runs["targets"])
    rows = split_by_group(tg.part_index, 0.1, 0.1, 0)["train"]
    for kind in ("ae1", "ae3"):
        rng = ckpt.read_sidecar(runs[kind])["training_range"]
        assert rng["mass_kg"] == [float(tg.physical[rows, 0].min()), float(tg.physical[rows, 0].max())]
        sizes = ex.stock_edge[rows] * ex.scale[rows]
        assert rng["size_m"] == [float(sizes.min()), float(sizes.max())]
        assert rng["generator"]["edge_range"] == [0.04, 0.055]  # the tiny datasets' stock edges
    assert ckpt.read_sidecar(runs["ae2"]).get("training_range") is None  # fingertips: not a target range
    side = ckpt.read_sidecar(runs["ae1"])
    assert tr.warn_outside(tg.physical[rows[0]].numpy(), side, size=float(sizes[0])) is None
    big = tg.physical[rows[0]].numpy().copy()
    big[0] = 1.24  # a 100 mm PLA cube's mass
    line = tr.warn_outside(big, side, "these weights", size=0.1)
    assert line is not None and "\n" not in line
    assert "mass 1240 g (trained" in line
    assert "size 100 mm (trained" in line and "these weights" in line


def test_range_script_reproduces_the_stored_range(runs: dict, tmp_path: Path) -> None:
    side = ckpt.read_sidecar(runs["ae1"])
    assert tr.range_of_split(runs["targets"], side["training"]) == side["training_range"]
    assert tr.main(["--checkpoint", str(runs["ae1"]), "--data", str(tmp_path / "other.h5")]) == 2


def test_shipped_weights_carry_a_training_range() -> None:
    """The range is AE1's training data's: targets16.h5, or for tuned-pose-6d, whose AE1 is the full
    reproduction's, the same paper-size set that `reproduce --scale full` names targets.h5."""
    ranges = {}
    for name in ("ae3-tuned-pose.json", "ae3-tuned-pose-6d.json", "ae3.json", "ae3-random.json"):
        side = json.loads((Path(tr.__file__).parent / "weights" / name).read_text())
        rng = ranges[name] = side["training_range"]
        assert Path(side["training"]["data"]).name == "targets16.h5"
        assert rng["source"] == ("targets.h5" if name == "ae3-tuned-pose-6d.json" else "targets16.h5")
        assert rng["size_m"][0] < rng["size_m"][1] <= rng["generator"]["edge_range"][1]
    six, four = ranges["ae3-tuned-pose-6d.json"], ranges["ae3-tuned-pose.json"]
    assert set(six) == set(four) and six["generator"] == four["generator"]
    for key in set(six) - {"source", "generator"}:  # the same parts, up to the last bit of a sum's order
        assert six[key] == pytest.approx(four[key], rel=1e-12), key


def test_the_warning_names_shipped_weights_trained_on_parts_like_it() -> None:
    from grammargrasp import weights

    default, wide = (weights.load(n)[1] for n in ("tuned-pose-6d", "every-size"))
    p = np.array([0.9, 0.0, 0.0, 0.0, 1e-3, 1e-3, 1.2e-3, 0.4])  # 900 g, 95 mm: a FeatureNet-sized part
    line = tr.warn_outside(p, default, "the tuned-pose-6d weights", 0.095, "tuned-pose-6d")
    assert "mass 900 g (trained 13.6 to 518 g)" in line and line.endswith("(--weights every-size)")
    assert tr.warn_outside(p, wide, "the every-size weights", 0.095, "every-size") is None  # inside its range
    heavy = p.copy()
    heavy[0] = 5.0  # no shipped weights saw a 5 kg part: the warning suggests none
    line = tr.warn_outside(heavy, wide, "the every-size weights", 0.095, "every-size")
    assert "mass 5000 g (trained 14.2 to 1642 g)" in line and "--weights" not in line
    assert tr.covering_weights(p, 0.095, skip="every-size") is None


def test_import_mesh_warns_about_a_part_outside_the_training_range(tmp_path: Path) -> None:
    import trimesh

    trimesh.creation.box((116, 116, 116)).export(tmp_path / "big.stl")
    proc = run_cli("data", "import-mesh", "big.stl", "--units", "mm", "--out", "b.h5", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if f"outside what the {DEFAULT} weights were trained on" in ln]
    assert len(lines) == 1 and "size 116 mm (trained 34 to 110 mm)" in lines[0] and "mass" in lines[0]
    assert "--weights" not in lines[0]  # no shipped weights saw a part this large
    for edge in (100, 50):  # a FeatureNet-sized cube and a default-sized one: inside the default's range
        trimesh.creation.box((edge,) * 3).export(tmp_path / f"ok{edge}.stl")
        proc = run_cli("data", "import-mesh", f"ok{edge}.stl", "--units", "mm", "--out", f"o{edge}.h5", cwd=tmp_path)
        assert proc.returncode == 0 and "outside what" not in proc.stderr, proc.stderr


def test_cube_rotations_keep_a_100_mm_stock_axis_aligned(tmp_path: Path) -> None:
    assert len(np.unique(CUBE_ROTATIONS.round(12), axis=0)) == 24
    for q in CUBE_ROTATIONS:
        m = quat_to_matrix(q)
        assert np.allclose(m, m.round(), atol=1e-12) and np.isclose(np.linalg.det(m), 1.0)
    cfg = TargetConfig(parts=24, samples=24, edge_range=(0.1, 0.1), scale_range=(1.0, 1.0), rotation="cube")
    a = generate_targets(tmp_path / "a.h5", cfg, seed=2, progress=False)
    b = generate_targets(tmp_path / "b.h5", cfg, seed=2, progress=False)
    ta, tb = load_targets(a), load_targets(b)
    assert torch.equal(ta.voxels, tb.voxels) and torch.equal(ta.physical, tb.physical)
    ex = load_target_extras(a)
    stock, _ = sample_stock(ex, np.arange(len(ta)), ta.voxels, ta.grid_n)
    assert not (ta.voxels.bool() & ~stock).any() and stock.flatten(1).sum(1).min() >= 12**3
    with pytest.raises(Exception, match="rotation must be"):
        TargetConfig(parts=1, samples=1, rotation="tilted")


def test_fit_rotations_span_every_part_size_that_fits_the_grid(tmp_path: Path) -> None:
    cfg = TargetConfig(parts=48, samples=48, edge_range=(0.04, 0.11), rotation="fit")
    rng = np.random.default_rng(5)
    axis_aligned = {tuple(q.round(9)) for q in CUBE_ROTATIONS}
    seen = {"small any pose": 0, "small aligned": 0, "large aligned": 0}
    for k in range(96):
        spec = sample_part(rng, k % 24, cfg)
        mesh = spec.mesh()
        aug = sample_augmentation(rng, mesh.vertices, spec.edge, cfg)
        assert np.all(np.abs(mesh.transformed(aug.matrix).vertices) <= cfg.extent / 2 + 1e-12)
        assert np.all(np.abs(aug.translation) <= cfg.max_shift) and spec.edge * aug.scale <= 0.11
        aligned = tuple(aug.rotation.round(9)) in axis_aligned
        if spec.edge * aug.scale * np.sqrt(3) < cfg.extent:  # fits in any rotation: the first draw is kept
            seen["small aligned" if aligned else "small any pose"] += 1
        elif spec.edge * aug.scale > 0.1 and aligned:
            seen["large aligned"] += 1
    assert seen["small aligned"] == 0 and seen["small any pose"] > 20 and seen["large aligned"] > 3, seen
    a = generate_targets(tmp_path / "a.h5", cfg, seed=2, progress=False)
    b = generate_targets(tmp_path / "b.h5", cfg, seed=2, progress=False)
    ta, tb = load_targets(a), load_targets(b)
    assert torch.equal(ta.voxels, tb.voxels) and torch.equal(ta.physical, tb.physical)
    with h5py.File(a, "r") as f:  # what `data targets` reports of the set: nothing below 69 mm is aligned
        poses = poses_by_size(f["parts/stock_edge"][:][f["samples/part_index"][:]] * f["samples/scale"][:],
                              f["samples/rotation"][:])
    assert sum(b["samples"] for b in poses["bands"]) == 48 and 0 < poses["axis_aligned"] < 1
    assert all(b["axis_aligned"] == 0 for b in poses["bands"] if b["size_mm"][1] <= 60)
    assert poses["bands"][-1]["axis_aligned"] > 0.5 and poses["size_mm"][1] <= 110
    too_wide = 0.065 * np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)  # 130 mm
    with pytest.raises(Exception, match="no augmentation keeps"):
        sample_augmentation(rng, too_wide, 0.1, TargetConfig(parts=1, samples=1, edge_range=(0.04, 0.11),
                                                             scale_range=(1.0, 1.0), rotation="fit"))


@pytest.mark.parametrize("argv, weights, heavy", [
    (["grasp", "--target", "box:0.115", "--pose", "0,0,0.02,0,1,0,0"], f"the {DEFAULT} weights", True),
    (["explore", "--target", "box:0.115,0.05,0.05", "--budget", "1", "--out", "e"], f"the {DEFAULT} weights", False),
])
def test_grasp_and_explore_warn_about_a_part_outside_the_training_range(argv: list[str], weights: str, heavy: bool,
                                                                        tmp_path: Path) -> None:
    proc = run_cli(*argv, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if "outside what" in ln]
    assert len(lines) == 1 and "size 115 mm (trained 34 to 110 mm)" in lines[0] and weights in lines[0]
    assert ("mass 1886 g (trained 14.2 to 1642 g)" in lines[0]) == heavy  # a 115 x 50 x 50 mm box weighs 357 g
    small = run_cli(*[("box:0.05" if a.startswith("box:") else "e2" if a == "e" else a) for a in argv], cwd=tmp_path)
    assert small.returncode == 0 and "outside what" not in small.stderr


@pytest.mark.parametrize("extra, says", [
    (["--edge-range", "0.1"], "--edge-range takes MIN,MAX"),
    (["--scale-range", "a,b"], "--scale-range takes MIN,MAX"),
    (["--edge-range", "0.05,0.2"], "does not fit"),
])
def test_data_targets_stock_options_refuse_bad_input_in_one_line(extra: list[str], says: str, tmp_path: Path) -> None:
    proc = run_cli("data", "targets", "--count", "2", "--parts", "2", "--workers", "1", "--out", "t.h5", *extra,
                   cwd=tmp_path)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and says in lines[0], proc.stderr
    assert not (tmp_path / "t.h5").exists()
