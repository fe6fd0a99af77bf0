"""The autoencoder ablation options of issue 10: voxel-stage normalisation, residual units, strided
downsampling, channel widths, learning-rate schedules, the feature-weighted reconstruction and the class
term. At their
defaults the models are the paper's, layer for layer; each option builds, trains, saves and reloads;
a scheduled run resumes bit-identically."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from safetensors import safe_open
from safetensors.torch import load_file
from test_train import TINY, write_fingertips, write_targets

from grammargrasp import checkpoint as ckpt
from grammargrasp.commands import train as train_cmd
from grammargrasp.errors import InputError
from grammargrasp.feature_metrics import stock_voxels
from grammargrasp.metrics import evaluate_checkpoint
from grammargrasp.models import TargetAE, TargetAEConfig, ae1_loss
from grammargrasp.models.layers import VoxelDecoder, VoxelEncoder
from grammargrasp.train import AE1Config, AE2Config, load_targets, train_ae1, train_ae2
from grammargrasp.train.data import load_target_extras
from grammargrasp.train.jobs import class_labels, removed_material
from grammargrasp.train.loop import lr_at

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("data")
    return {"targets": write_targets(d / "t.h5"), "fingertips": write_fingertips(d / "f.h5")}


def test_the_defaults_are_the_papers_layers_under_their_old_names() -> None:
    enc = VoxelEncoder(16, (8, 32, 64))
    assert [type(m).__name__ for m in enc.net] == ["Conv3d", "ReLU", "MaxPool3d"] * 3
    assert list(enc.state_dict()) == [f"net.{i}.{p}" for i in (0, 3, 6) for p in ("weight", "bias")]
    dec = VoxelDecoder(16, (8, 32, 64), 256)
    assert [type(m).__name__ for m in dec.net] == ["ConvTranspose3d", "ReLU"] * 3 + ["Conv3d"]
    # the shipped checkpoint, made before the options existed, loads into the default architecture
    model, side = ckpt.load_model(Path(ckpt.__file__).parent / "weights" / "ae3.safetensors", "ae3")
    assert (model.ae1.config.norm, model.ae1.config.block, model.ae1.config.downsample) == ("none", "plain", "maxpool")


@pytest.mark.parametrize("n", [16, 32])
@pytest.mark.parametrize("norm,block,downsample", [("group", "plain", "maxpool"), ("none", "residual", "maxpool"),
                                                   ("none", "plain", "strided"), ("group", "residual", "strided")])
def test_every_option_keeps_the_shapes(n: int, norm: str, block: str, downsample: str) -> None:
    cfg = TargetAEConfig(grid_n=n, channels=(4, 8, 16), hidden=32, norm=norm, block=block, downsample=downsample)
    model = TargetAE(cfg)
    vox = (torch.rand(3, n, n, n) > 0.5).to(torch.uint8)
    z = model.encode(vox, torch.rand(3, 8), torch.rand(3, 3))
    logits, v = model.decode_parts(z)
    assert z.shape == (3, 32) and logits.shape == (3, n, n, n) and v.shape == (3, 11)
    kinds = {type(m).__name__ for m in model.modules()}
    assert ("GroupNorm" in kinds) == (norm == "group") and ("ResidualUnit" in kinds) == (block == "residual")
    assert ("MaxPool3d" in kinds) == (downsample == "maxpool")


def test_unknown_options_are_clear_errors() -> None:
    with pytest.raises(ValueError, match="norm 'batch'.*none, group"):
        TargetAEConfig(norm="batch")
    with pytest.raises(ValueError, match="block"):
        AE1Config(data="x", block="dense")
    with pytest.raises(ValueError, match="lr_schedule 'step'"):
        AE2Config(data="x", lr_schedule="step")
    with pytest.raises(ValueError, match="feature_weight"):
        AE1Config(data="x", feature_weight=-1.0)


def test_lr_schedules_by_hand() -> None:
    assert lr_at("constant", 0.1, 7, 10) == 0.1
    assert lr_at("cosine", 0.1, 0, 10) == pytest.approx(0.1)
    assert lr_at("cosine", 0.1, 5, 10) == pytest.approx(0.05)
    assert lr_at("cosine", 0.1, 10, 10) == pytest.approx(0.0, abs=1e-15)
    assert lr_at("onecycle", 0.1, 0, 100) == pytest.approx(0.1 / 25)
    assert lr_at("onecycle", 0.1, 30, 100) == pytest.approx(0.1)
    assert lr_at("onecycle", 0.1, 100, 100) == pytest.approx(0.1 / 25e4)
    rise = [lr_at("onecycle", 0.1, k, 100) for k in range(31)]
    fall = [lr_at("onecycle", 0.1, k, 100) for k in range(30, 101)]
    assert rise == sorted(rise) and fall == sorted(fall, reverse=True)


def _param_group_lr(path: Path) -> float:
    with safe_open(str(path), "pt") as f:
        return json.loads(f.metadata()["state"])["param_groups"][0]["lr"]


@pytest.mark.parametrize("option", [dict(norm="group"), dict(block="residual"), dict(downsample="strided"),
                                    dict(channels=(4, 4, 8))])
def test_each_option_trains_saves_and_reloads_exactly(option: dict, data: dict[str, Path], tmp_path: Path) -> None:
    kw = {**TINY, **option}
    r1 = train_ae1(AE1Config(data=str(data["targets"]), out=str(tmp_path / "ae1"), epochs=1, latent=6, **kw))
    r2 = train_ae2(AE2Config(data=str(data["fingertips"]), out=str(tmp_path / "ae2"), epochs=1, latent=8,
                             pose_latent=3, **kw))
    for r, kind in ((r1, "ae1"), (r2, "ae2")):
        model, side = ckpt.load_model(r.checkpoint, kind)
        for key, value in option.items():
            assert getattr(model.config, key) == value
            assert side["training"][key] == (list(value) if isinstance(value, tuple) else value)
        assert math.isfinite(r.best_val_loss)
    tg = load_targets(data["targets"])
    model, _ = ckpt.load_model(r1.checkpoint, "ae1")
    with torch.no_grad():
        a = model.encode(tg.voxels[:4], tg.physical[:4], tg.environment[:4])
        b = model.encode(tg.voxels[:4], tg.physical[:4], tg.environment[:4])
    torch.testing.assert_close(a, b, rtol=0, atol=0)


def test_a_scheduled_run_sets_each_steps_rate(data: dict[str, Path], tmp_path: Path) -> None:
    kw = dict(data=str(data["targets"]), latent=6, patience=50, **TINY)
    train_ae1(AE1Config(out=str(tmp_path / "cos"), epochs=4, lr_schedule="cosine", **kw))
    # 10 parts x 3 samples, 8 training parts: 24 samples = 3 steps of 8 a epoch, 12 in all; the last is step 11
    assert _param_group_lr(tmp_path / "cos" / "last.safetensors") == pytest.approx(lr_at("cosine", 1e-3, 11, 12))
    train_ae1(AE1Config(out=str(tmp_path / "const"), epochs=1, **kw))
    assert _param_group_lr(tmp_path / "const" / "last.safetensors") == 1e-3
    a, b = (load_file(tmp_path / d / "ae1.safetensors") for d in ("cos", "const"))
    assert any(not torch.equal(a[k], b[k]) for k in a)


def test_resume_of_a_scheduled_run_matches_the_uninterrupted_run(data: dict[str, Path], tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    from grammargrasp.train import loop

    kw = dict(data=str(data["targets"]), latent=6, patience=50, lr_schedule="onecycle", **TINY)
    train_ae1(AE1Config(out=str(tmp_path / "full"), epochs=4, **kw))
    real_validate = loop.validate
    calls = {"n": 0}

    def killed_after_two_epochs(job, batch_size):  # noqa: ANN001, ANN202 - the loop's own signature
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt  # a kill during epoch 3: its state is never written
        return real_validate(job, batch_size)

    monkeypatch.setattr(loop, "validate", killed_after_two_epochs)
    with pytest.raises(KeyboardInterrupt):
        train_ae1(AE1Config(out=str(tmp_path / "cut"), epochs=4, **kw))
    monkeypatch.setattr(loop, "validate", real_validate)
    with pytest.raises(InputError, match="another configuration"):
        train_ae1(AE1Config(out=str(tmp_path / "cut"), epochs=6, **kw), resume=True)  # the schedule spans --epochs
    train_ae1(AE1Config(out=str(tmp_path / "cut"), epochs=4, **kw), resume=True)
    for name in ("last.safetensors", "ae1.safetensors"):
        a, b = load_file(tmp_path / "full" / name), load_file(tmp_path / "cut" / name)
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a), name


def test_removed_material_is_the_stock_the_part_leaves_empty(data: dict[str, Path]) -> None:
    tg = load_targets(data["targets"])
    ex = load_target_extras(data["targets"])
    removed = removed_material(tg)
    stock = torch.from_numpy(stock_voxels(ex.stock_edge, ex.rotation, ex.scale, ex.translation, tg.grid_n,
                                          ex.extent))
    assert removed.dtype == torch.uint8 and removed.shape == tg.voxels.shape
    assert torch.equal(removed.bool(), stock & (tg.voxels == 0))
    assert removed.sum() > 0 and (removed.bool() & (tg.voxels == 1)).sum() == 0


def test_a_dataset_without_stocks_is_refused_for_the_feature_weighting(tmp_path: Path) -> None:
    path = write_targets(tmp_path / "t.h5", drop="parts/stock_edge")
    with pytest.raises(InputError, match="--feature-weight"):
        removed_material(load_targets(path))


def test_feature_weighted_bce_by_hand() -> None:
    torch.manual_seed(0)
    model = TargetAE(TargetAEConfig(grid_n=8, channels=(2, 2, 2), hidden=8, latent=4))
    vox = (torch.rand(2, 8, 8, 8) > 0.5).to(torch.uint8)
    removed = ((torch.rand(2, 8, 8, 8) > 0.7) & (vox == 0)).to(torch.uint8)
    p, e = torch.rand(2, 8), torch.rand(2, 3)
    plain, parts0 = ae1_loss(model, vox, p, e, pos_weight=2.0)
    weighted, parts = ae1_loss(model, vox, p, e, pos_weight=2.0, removed=removed, feature_weight=3.0)
    z = model.encode(vox.float(), p, e)
    logits, _ = model.decode_parts(z)
    w = 1.0 + 3.0 * removed.float()
    by_hand = F.binary_cross_entropy_with_logits(logits, vox.float(), weight=w, pos_weight=torch.tensor(2.0))
    torch.testing.assert_close(parts["voxel"], by_hand)
    assert parts["voxel"] > parts0["voxel"]  # the removed cells are empty cells the model gets partly wrong
    assert torch.equal(ae1_loss(model, vox, p, e, pos_weight=2.0, removed=removed, feature_weight=0.0)[0], plain)


def test_feature_weighted_training_runs_and_records_its_weight(data: dict[str, Path], tmp_path: Path) -> None:
    r = train_ae1(AE1Config(data=str(data["targets"]), out=str(tmp_path / "fw"), epochs=1, latent=6,
                            feature_weight=4.0, **TINY))
    _, side = ckpt.load_model(r.checkpoint, "ae1")
    assert side["training"]["feature_weight"] == 4.0 and np.isfinite(r.best_val_loss)


def test_class_term_by_hand_leaves_unknown_labels_out() -> None:
    torch.manual_seed(0)
    model = TargetAE(TargetAEConfig(grid_n=8, channels=(2, 2, 2), hidden=8, latent=4, classes=24))
    vox = (torch.rand(3, 8, 8, 8) > 0.5).to(torch.uint8)
    p, e = torch.rand(3, 8), torch.rand(3, 3)
    labels = torch.tensor([5, -1, 17])
    plain, _ = ae1_loss(model, vox, p, e)
    total, parts = ae1_loss(model, vox, p, e, labels=labels, class_weight=0.5)
    z = model.encode(vox.float(), p, e)
    by_hand = F.cross_entropy(model.class_head(z[[0, 2]]), torch.tensor([5, 17]))
    torch.testing.assert_close(parts["class"], by_hand)
    torch.testing.assert_close(total, plain + 0.5 * by_hand)
    assert "class" not in ae1_loss(model, vox, p, e, labels=labels, class_weight=0.0)[1]
    with pytest.raises(ValueError, match="no class head"):
        TargetAE(TargetAEConfig(grid_n=8, channels=(2, 2, 2), hidden=8, latent=4)).class_logits(z)


def test_the_class_term_makes_the_class_linear_in_z() -> None:
    # 12 random shapes with 12 different labels: only the class term ties a label to a latent, and 300 Adam
    # steps on it fit every one; without the term the head is never trained and stays near chance.
    torch.manual_seed(0)
    vox = (torch.rand(12, 8, 8, 8) > 0.5).to(torch.uint8)
    p, e, labels = torch.rand(12, 8), torch.rand(12, 3), torch.arange(12) * 2
    accuracy = {}
    for w in (0.0, 1.0):
        torch.manual_seed(1)
        model = TargetAE(TargetAEConfig(grid_n=8, channels=(2, 4, 4), hidden=16, latent=8, classes=24))
        opt = torch.optim.Adam(model.parameters(), lr=1e-2)
        for _ in range(300):
            opt.zero_grad()
            ae1_loss(model, vox, p, e, labels=labels, class_weight=w)[0].backward()
            opt.step()
        with torch.no_grad():
            pred = model.class_logits(model.encode(vox.float(), p, e)).argmax(1)
        accuracy[w] = float((pred == labels).float().mean())
    assert accuracy[1.0] == 1.0 and accuracy[0.0] <= 0.25


def test_a_dataset_without_labels_is_refused_for_the_class_term(tmp_path: Path) -> None:
    path = write_targets(tmp_path / "t.h5", drop="samples/label")
    with pytest.raises(InputError, match="--class-weight"):
        class_labels(load_targets(path))
    with pytest.raises(ValueError, match="class_weight"):
        AE1Config(data="x", class_weight=-0.5)


def test_class_weighted_training_ships_its_head_and_evaluate_scores_it(data: dict[str, Path],
                                                                        tmp_path: Path) -> None:
    r = train_ae1(AE1Config(data=str(data["targets"]), out=str(tmp_path / "cw"), epochs=1, latent=6,
                            class_weight=1.0, test_fraction=0.2, **TINY))
    model, side = ckpt.load_model(r.checkpoint, "ae1")
    assert side["training"]["class_weight"] == 1.0 and model.config.classes == 24
    assert side["architecture"]["classes"] == 24
    m = evaluate_checkpoint("ae1", r.checkpoint, data["targets"])
    assert 0.0 <= m["class_head_accuracy"] <= 1.0 and "probe_class_accuracy" in m
    plain = train_ae1(AE1Config(data=str(data["targets"]), out=str(tmp_path / "p"), epochs=1, latent=6,
                                test_fraction=0.2, **TINY))
    assert ckpt.load_model(plain.checkpoint, "ae1")[0].config.classes == 0
    assert "class_head_accuracy" not in evaluate_checkpoint("ae1", plain.checkpoint, data["targets"])


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser()
    train_cmd.register(parser.add_subparsers())
    return parser


@pytest.mark.parametrize("argv,message", [
    (["train", "ae1", "--data", "t.h5", "--channels", "8,32"], "--channels '8,32': give three"),
    (["train", "ae3", "--data", "t.h5", "--fingertips", "f.h5", "--norm", "group"], "give them to train ae1 / ae2"),
    (["train", "ae2", "--data", "f.h5", "--feature-weight", "2"], "give it to train ae1"),
    (["train", "ae2", "--data", "f.h5", "--class-weight", "1"], "class head on AE1's z_T"),
])
def test_train_cli_refuses_misplaced_options(argv: list[str], message: str) -> None:
    args = _parser().parse_args(argv)
    with pytest.raises(InputError, match=message):
        args.func(args)


def test_train_cli_passes_the_options_through(data: dict[str, Path], tmp_path: Path) -> None:
    args = _parser().parse_args(["train", "ae1", "--data", str(data["targets"]), "--epochs", "1", "--batch-size", "8",
                                 "--latent", "6", "--threads", "1", "--channels", "2,4,4", "--norm", "group",
                                 "--block", "residual", "--downsample", "strided", "--feature-weight", "1.5",
                                 "--class-weight", "0.25", "--lr-schedule", "onecycle", "--out", str(tmp_path / "r")])
    assert args.func(args) == 0
    _, side = ckpt.load_model(tmp_path / "r" / "ae1.safetensors", "ae1")
    t = side["training"]
    assert (t["channels"], t["norm"], t["block"], t["downsample"], t["feature_weight"], t["lr_schedule"]) == (
        [2, 4, 4], "group", "residual", "strided", 1.5, "onecycle")
    assert t["class_weight"] == 0.25
