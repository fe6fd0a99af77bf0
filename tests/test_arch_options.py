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
from test_train import TINY, kill_in_validation, write_fingertips, write_targets

from grammargrasp import checkpoint as ckpt
from grammargrasp.commands import train as train_cmd
from grammargrasp.errors import InputError
from grammargrasp.feature_metrics import stock_voxels
from grammargrasp.metrics import evaluate_checkpoint
from grammargrasp.models import TargetAE, TargetAEConfig, ae1_loss
from grammargrasp.models.layers import VoxelDecoder, VoxelEncoder, standardiser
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
    kw = dict(data=str(data["targets"]), latent=6, patience=50, lr_schedule="onecycle", **TINY)
    train_ae1(AE1Config(out=str(tmp_path / "full"), epochs=4, **kw))
    kill_in_validation(monkeypatch, 3)  # a kill during epoch 3: its state is never written
    with pytest.raises(KeyboardInterrupt):
        train_ae1(AE1Config(out=str(tmp_path / "cut"), epochs=4, **kw))
    monkeypatch.undo()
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


def test_class_only_loss_is_the_cross_entropy_alone() -> None:
    torch.manual_seed(0)
    model = TargetAE(TargetAEConfig(grid_n=8, channels=(2, 2, 2), hidden=8, latent=4, classes=24))
    vox = (torch.rand(3, 8, 8, 8) > 0.5).to(torch.uint8)
    p, e, labels = torch.rand(3, 8), torch.rand(3, 3), torch.tensor([5, -1, 17])
    total, parts = ae1_loss(model, vox, p, e, labels=labels, class_weight=1.0, reconstruct=False)
    by_hand = F.cross_entropy(model.class_head(model.encode(vox.float(), p, e)[[0, 2]]), torch.tensor([5, 17]))
    torch.testing.assert_close(total, by_hand)
    assert list(parts) == ["class"]
    with pytest.raises(ValueError, match="without reconstruction"):
        ae1_loss(model, vox, p, e, reconstruct=False)


def test_class_only_training_fits_the_labels_and_leaves_the_decoder_untouched() -> None:
    # 12 random shapes, 12 labels: asked for the class alone, encoder and head fit every label, and the
    # decoder, which no term reaches, keeps its initial weights exactly
    torch.manual_seed(0)
    vox = (torch.rand(12, 8, 8, 8) > 0.5).to(torch.uint8)
    p, e, labels = torch.rand(12, 8), torch.rand(12, 3), torch.arange(12) * 2
    model = TargetAE(TargetAEConfig(grid_n=8, channels=(2, 4, 4), hidden=16, latent=8, classes=24))
    before = {k: v.clone() for k, v in model.state_dict().items()}
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    for _ in range(300):
        opt.zero_grad()
        ae1_loss(model, vox, p, e, labels=labels, class_weight=1.0, reconstruct=False)[0].backward()
        opt.step()
    with torch.no_grad():
        pred = model.class_logits(model.encode(vox.float(), p, e)).argmax(1)
    assert bool((pred == labels).all())
    after = model.state_dict()
    decoder = [k for k in after if k.startswith(("decoder.", "from_latent.", "vector_head."))]
    assert decoder and all(torch.equal(after[k], before[k]) for k in decoder)
    assert not torch.equal(after["class_head.weight"], before["class_head.weight"])


def test_a_class_only_ae1_is_scored_as_a_classifier_and_refused_by_ae3(data: dict[str, Path],
                                                                      tmp_path: Path) -> None:
    from grammargrasp.train import AE3Config, train_ae3

    r = train_ae1(AE1Config(data=str(data["targets"]), out=str(tmp_path / "co"), epochs=1, latent=6,
                            class_only=True, test_fraction=0.2, **TINY))
    side = ckpt.read_sidecar(r.checkpoint, "ae1")
    assert side["training"]["class_only"] is True and side["architecture"]["classes"] == 24
    assert set(r.metrics) == {"class_head_accuracy", "class_head_accuracy_by_class"}
    m = evaluate_checkpoint("ae1", r.checkpoint, data["targets"])
    assert m["class_only"] is True and "iou" not in m and "probe_class_accuracy" in m
    assert 0.0 <= m["class_head_accuracy"] <= 1.0
    assert all(0.0 <= a <= 1.0 for a in m["class_head_accuracy_by_class"].values())
    with pytest.raises(InputError, match="--plot"):
        evaluate_checkpoint("ae1", r.checkpoint, data["targets"], plot=tmp_path / "x.png")
    r2 = train_ae2(AE2Config(data=str(data["fingertips"]), out=str(tmp_path / "f"), epochs=1, latent=8, pose_latent=3,
                             **TINY))
    with pytest.raises(InputError, match="--class-only is a classifier"):
        train_ae3(AE3Config(data=str(data["targets"]), fingertips=str(data["fingertips"]), ae1=str(r.checkpoint),
                            ae2=str(r2.checkpoint), out=str(tmp_path / "c"), epochs=1, batch_size=8, threads=1))
    with pytest.raises(ValueError, match="class_only"):
        AE1Config(data="x", class_only=True, feature_weight=1.0)


# --- AE1's physical vector standardised in log space (--log-scales) -----------------------------------------


def _log_model(masses: list[float]) -> tuple[TargetAE, torch.Tensor, torch.Tensor]:
    """An AE1 with log_scales, standardised on parts of the given masses (moments ~ mass^(5/3))."""
    m = torch.tensor(masses, dtype=torch.float32)[:, None]
    p = torch.cat([m, 0.01 * torch.randn(len(masses), 3), 1e-4 * m ** (5 / 3) * torch.tensor([1.0, 1.5, 2.0]),
                   torch.full((len(masses), 1), 0.5)], dim=1)
    e = torch.tensor([[50.0, 20.0, 300.0]]).expand(len(masses), 3) + torch.randn(len(masses), 3)
    model = TargetAE(TargetAEConfig(grid_n=8, channels=(2, 2, 2), hidden=8, latent=4, log_scales=True))
    mean, std = standardiser(model.vector_features(p, e))
    model.set_normalisation(mean, std, standardiser(torch.cat([p, e], dim=1))[1])
    return model, p, e


def test_log_scales_weigh_a_relative_error_alike_on_small_and_large_parts() -> None:
    from grammargrasp.models import LOG_COLUMNS

    torch.manual_seed(0)
    model, p, e = _log_model([0.014, 0.05, 0.2, 0.8, 1.6])
    v = model.normalise_vector(p, e)
    si = torch.cat([p, e], dim=1)
    logs = list(LOG_COLUMNS)
    by_hand = si.clone()
    by_hand[:, logs] = si[:, logs].log()
    torch.testing.assert_close(v, (by_hand - model.vector_mean) / model.vector_std)
    torch.testing.assert_close(model._from_standard(v), si, rtol=1e-5, atol=1e-7)  # exp undoes the log
    # 10 % too heavy costs the same standardised error on the 14 g part as on the 1.6 kg one
    heavy = p.clone()
    heavy[:, 0] *= 1.1
    d = (model.normalise_vector(heavy, e) - v)[:, 0]
    torch.testing.assert_close(d, torch.full_like(d, d[0].item()))
    # the vector tolerance stays in SI units, not in the log units of vector_std
    torch.testing.assert_close(model.vector_scale, standardiser(si)[1])
    assert not torch.allclose(model.vector_scale, model.vector_std)
    with pytest.raises(ValueError, match="si_std"):
        model.set_normalisation(model.vector_mean, model.vector_std)


def test_a_log_scales_ae1_trains_reloads_decodes_positive_masses_and_feeds_ae3(data: dict[str, Path],
                                                                           tmp_path: Path) -> None:
    from grammargrasp.train import AE3Config, train_ae3

    r = train_ae1(AE1Config(data=str(data["targets"]), out=str(tmp_path / "log"), epochs=1, latent=6,
                            log_scales=True, test_fraction=0.2, **TINY))
    model, side = ckpt.load_model(r.checkpoint, "ae1")
    assert model.config.log_scales and side["training"]["log_scales"] is True
    assert side["normalisation"]["log_columns"] == [0, 4, 5, 6]
    tr = load_targets(data["targets"])
    with torch.no_grad():
        phys, env = model.decode_vector(torch.randn(50, 6, generator=torch.Generator().manual_seed(0)) * 3)
    assert bool((phys[:, [0, 4, 5, 6]] > 0).all())  # exp: no latent decodes a mass or moment <= 0
    m = evaluate_checkpoint("ae1", r.checkpoint, data["targets"])
    assert math.isfinite(m["mass_rel_error"]) and 0.0 <= m["vector_accuracy"] <= 1.0
    plain = ckpt.load_model(Path(ckpt.__file__).parent / "weights" / "ae3.safetensors", "ae3")[0].ae1
    assert plain.config.log_scales is False and "vector_si_std" not in plain.state_dict()
    r2 = train_ae2(AE2Config(data=str(data["fingertips"]), out=str(tmp_path / "f"), epochs=1, latent=8, pose_latent=3,
                             **TINY))
    r3 = train_ae3(AE3Config(data=str(data["targets"]), fingertips=str(data["fingertips"]), ae1=str(r.checkpoint),
                             ae2=str(r2.checkpoint), out=str(tmp_path / "c"), epochs=1, latent=4, batch_size=8,
                             threads=1, test_fraction=0.2))
    assert ckpt.load_model(r3.checkpoint, "ae3")[0].ae1.config.log_scales
    assert math.isfinite(r3.metrics["target_mass_rel_error"]) and len(tr.physical)


def test_the_fusion_skip_is_a_linear_path_beside_each_mlp_and_absent_by_default() -> None:
    from grammargrasp.models import FusionAE, FusionAEConfig

    plain = FusionAE(FusionAEConfig(target_latent=6, fingertip_latent=8, latent=5, hidden=(12,)))
    assert not any("skip" in k for k in plain.state_dict())
    ae = FusionAE(FusionAEConfig(target_latent=6, fingertip_latent=8, latent=5, hidden=(12,), skip=True))
    assert {k for k in ae.state_dict() if "skip" in k} == {"encoder_skip.weight", "decoder_skip.weight"}
    assert [k for k in ae.state_dict() if "skip" not in k] == list(plain.state_dict())  # the rest unchanged
    z = torch.randn(4, 14, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        for mlp in (ae.encoder, ae.decoder):  # with the MLPs' outputs zeroed only the linear paths are left
            last = [m for m in mlp.modules() if isinstance(m, torch.nn.Linear)][-1]
            last.weight.zero_()
            last.bias.zero_()
        torch.testing.assert_close(ae.encode(z), ae.encoder_skip(ae.normalise(z)))
        back = ae.decoder_skip(ae.encoder_skip(ae.normalise(z)))
        torch.testing.assert_close(ae.decode_normalised(ae.encode(z)), back)


def test_a_fusion_skip_ae3_trains_reloads_and_scores(data: dict[str, Path], tmp_path: Path) -> None:
    r1 = train_ae1(AE1Config(data=str(data["targets"]), out=str(tmp_path / "t"), epochs=1, latent=6,
                             test_fraction=0.2, **TINY))
    r2 = train_ae2(AE2Config(data=str(data["fingertips"]), out=str(tmp_path / "f"), epochs=1, latent=8, pose_latent=3,
                             **TINY))
    args = _parser().parse_args(["train", "ae3", "--data", str(data["targets"]), "--fingertips",
                                 str(data["fingertips"]), "--ae1", str(r1.checkpoint), "--ae2", str(r2.checkpoint),
                                 "--epochs", "2", "--batch-size", "8", "--latent", "4", "--threads", "1",
                                 "--fusion-skip", "--out", str(tmp_path / "c")])
    assert args.func(args) == 0
    model, side = ckpt.load_model(tmp_path / "c" / "ae3.safetensors", "ae3")
    assert model.ae3.config.skip and side["training"]["skip"] is True
    assert not torch.equal(model.ae3.encoder_skip.weight, torch.zeros_like(model.ae3.encoder_skip.weight))
    m = evaluate_checkpoint("ae3", tmp_path / "c" / "ae3.safetensors", data["targets"], data["fingertips"],
                            split="val")
    assert 0 <= m["latent_accuracy"] <= 1 and 0 <= m["linear_latent_accuracy"] <= 1


def test_log_scales_refuse_a_set_with_a_mass_that_has_no_logarithm(tmp_path: Path) -> None:
    import h5py

    bad = write_targets(tmp_path / "bad.h5")
    with h5py.File(bad, "r+") as f:
        f["samples/physical"][0, 0] = 0.0
    with pytest.raises(InputError, match="no logarithm.*without --log-scales"):
        train_ae1(AE1Config(data=str(bad), out=str(tmp_path / "r"), epochs=1, latent=6, log_scales=True, **TINY))
    assert not (tmp_path / "r" / "ae1.safetensors").exists()


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser()
    train_cmd.register(parser.add_subparsers())
    return parser


@pytest.mark.parametrize("argv,message", [
    (["train", "ae1", "--data", "t.h5", "--channels", "8,32"], "--channels '8,32': give three"),
    (["train", "ae3", "--data", "t.h5", "--fingertips", "f.h5", "--norm", "group"], "give them to train ae1 / ae2"),
    (["train", "ae2", "--data", "f.h5", "--feature-weight", "2"], "give it to train ae1"),
    (["train", "ae2", "--data", "f.h5", "--class-weight", "1"], "class head on AE1's z_T"),
    (["train", "ae2", "--data", "f.h5", "--class-only"], "classifier: give it to train ae1"),
    (["train", "ae3", "--data", "t.h5", "--fingertips", "f.h5", "--log-scales"], "physical vector: give it to "
                                                                               "train ae1"),
    (["train", "ae1", "--data", "t.h5", "--class-only", "--class-weight", "1"], "trains the class alone"),
    (["train", "ae1", "--data", "t.h5", "--target-rows", "64"], "give them to train ae3 --grasps"),
    (["train", "ae2", "--data", "f.h5", "--fusion-hidden", "64,64"], "give them to train ae3"),
    (["train", "ae1", "--data", "t.h5", "--fusion-skip"], "give them to train ae3"),
    (["train", "ae3", "--data", "t.h5", "--fingertips", "f.h5", "--fusion-hidden", "64,x"], "positive layer widths"),
    (["train", "ae3", "--data", "t.h5", "--fingertips", "f.h5", "--target-rows", "64"], "give grasps"),
    (["train", "ae3", "--data", "t.h5", "--fingertips", "f.h5", "--grasps", "g.h5", "--target-rows", "-1"], ">= 0"),
])
def test_train_cli_refuses_misplaced_options(argv: list[str], message: str) -> None:
    args = _parser().parse_args(argv)
    with pytest.raises(InputError, match=message):
        args.func(args)


def test_train_cli_passes_the_options_through(data: dict[str, Path], tmp_path: Path) -> None:
    args = _parser().parse_args(["train", "ae1", "--data", str(data["targets"]), "--epochs", "1", "--batch-size", "8",
                                 "--latent", "6", "--threads", "1", "--channels", "2,4,4", "--norm", "group",
                                 "--block", "residual", "--downsample", "strided", "--feature-weight", "1.5",
                                 "--class-weight", "0.25", "--lr-schedule", "onecycle", "--log-scales",
                                 "--out", str(tmp_path / "r")])
    assert args.func(args) == 0
    _, side = ckpt.load_model(tmp_path / "r" / "ae1.safetensors", "ae1")
    t = side["training"]
    assert (t["channels"], t["norm"], t["block"], t["downsample"], t["feature_weight"], t["lr_schedule"]) == (
        [2, 4, 4], "group", "residual", "strided", 1.5, "onecycle")
    assert t["class_weight"] == 0.25 and t["log_scales"] is True


# --- AE2's rotation output: a quaternion (the paper's) or two matrix columns ("6d") ------------------------


def _unit_quats(n: int, seed: int) -> torch.Tensor:
    q = F.normalize(torch.randn(n, 4, generator=torch.Generator().manual_seed(seed), dtype=torch.float64), dim=1)
    return q * torch.where(q[:, :1] < 0, -1.0, 1.0)


def test_matrix_quat_inverts_the_rotation_matrix_everywhere_with_finite_gradients() -> None:
    from grammargrasp.models.layers import matrix_quat, quat_matrix_features, rot6d_matrix

    q = torch.cat([_unit_quats(2000, 0), torch.tensor([[0.0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1],
                                                       [1e-9, 0.6, 0.8, 0]], dtype=torch.float64)])
    m = quat_matrix_features(q).reshape(-1, 3, 3)
    torch.testing.assert_close(matrix_quat(m), q, rtol=0, atol=1e-12)  # each of Shepperd's four ways taken
    columns = torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)
    torch.testing.assert_close(rot6d_matrix(columns), m, rtol=0, atol=1e-12)
    raw = torch.randn(64, 6, generator=torch.Generator().manual_seed(1), dtype=torch.float64, requires_grad=True)
    r = rot6d_matrix(raw)
    torch.testing.assert_close(r @ r.transpose(-1, -2), torch.eye(3, dtype=torch.float64).expand(64, 3, 3),
                               rtol=0, atol=1e-12)
    assert torch.allclose(torch.linalg.det(r), torch.ones(64, dtype=torch.float64))
    matrix_quat(r).sum().backward()
    assert torch.isfinite(raw.grad).all() and raw.grad.abs().sum() > 0


def test_6d_pose_loss_by_hand() -> None:
    from grammargrasp.models import pose_loss

    truth = torch.tensor([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]])  # identity: columns (1,0,0), (0,1,0)
    exact = torch.tensor([[1.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.5, 2.0, 0.0]])  # 1 off in x; columns fixed by G-S
    assert pose_loss(exact, truth, "6d").item() == pytest.approx(1.0 / 7.0)
    turned = torch.tensor([[0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0]])  # 180 deg about z
    assert pose_loss(turned, truth, "6d").item() == pytest.approx((8.0 / 8.0) / 7.0)  # ||diag(-2,-2,0)||^2 / 8
    small = 0.01  # about z: ||R - R^||_F^2 / 8 = (1 - cos) / 2, the quaternion term's theta^2 / 4 to first order
    tilt = torch.tensor([[0.0, 0.0, 0.0, math.cos(small), math.sin(small), 0.0, -math.sin(small), math.cos(small),
                          0.0]])
    quat = torch.tensor([[0.0, 0.0, 0.0, math.cos(small / 2), 0.0, 0.0, math.sin(small / 2)]])
    assert pose_loss(tilt, truth, "6d").item() == pytest.approx(pose_loss(quat, truth).item(), rel=1e-3)


def test_a_6d_ae2_trains_saves_reloads_and_decodes_unit_quaternions(data: dict[str, Path], tmp_path: Path) -> None:
    from grammargrasp import weights

    r = train_ae2(AE2Config(data=str(data["fingertips"]), out=str(tmp_path / "ae2"), epochs=1, latent=8,
                            pose_latent=3, rotation="6d", **TINY))
    model, side = ckpt.load_model(r.checkpoint, "ae2")
    assert model.config.rotation == "6d" and side["training"]["rotation"] == "6d"
    assert model.pose_decoder[-1].out_features == 9 and math.isfinite(r.best_val_loss)
    pose = torch.cat([0.02 * torch.randn(5, 3, dtype=torch.float64), _unit_quats(5, 2)], dim=1)
    with torch.no_grad():
        n = model.config.grid_n
        out = model.decode_pose(model.encode(torch.zeros(5, n, n, n, dtype=torch.uint8), pose))
    assert out.shape == (5, 7) and torch.allclose(out[:, 3:].norm(dim=1), torch.ones(5)) and (out[:, 3] >= 0).all()
    shipped, _ = weights.load("grasp-aware")  # sidecars older than the option read as the paper's quaternion
    assert shipped.ae2.config.rotation == "quat" and shipped.ae2.pose_decoder[-1].out_features == 7
    with pytest.raises(ValueError, match="rotation 'euler'.*quat, 6d"):
        AE2Config(data="x", rotation="euler")


def test_the_6d_output_follows_new_rotations_that_the_quaternion_output_jumps_on() -> None:
    """The quaternion of a rotation is not a continuous function of it (q and -q, cut where w = 0), so a
    pose decoder that outputs one must jump somewhere, and new rotations near the jump come back far off;
    two matrix columns need not jump. The same pose path, data, seed and steps, scored on rotations it
    was not trained on: the 6d output has the smaller mean error and a much shorter tail."""
    from grammargrasp.models import FingertipAE, FingertipAEConfig, pose_loss

    def poses(seed: int) -> torch.Tensor:
        position = 0.02 * torch.randn(1024, 3, generator=torch.Generator().manual_seed(seed), dtype=torch.float64)
        return torch.cat([position, _unit_quats(1024, seed + 1)], dim=1)

    train, new = poses(3), poses(8)
    errors = {}
    for rotation in ("quat", "6d"):
        torch.manual_seed(0)
        m = FingertipAE(FingertipAEConfig(channels=(2, 4, 4), hidden=16, pose_hidden=128, rotation=rotation))
        m.set_normalisation(train[:, :3].mean(0).float(), train[:, :3].std(0).float())
        opt = torch.optim.Adam([*m.pose_encoder.parameters(), *m.pose_decoder.parameters()], lr=1e-3)
        g = torch.Generator().manual_seed(5)
        for step in range(2000):
            for group in opt.param_groups:
                group["lr"] = 1e-3 * 0.5 * (1 + math.cos(math.pi * step / 2000))
            b = train[torch.randint(0, 1024, (128,), generator=g)]
            loss = pose_loss(m.pose_decoder(m.pose_encoder(m.pose_features(b))), m.normalise_pose(b), rotation)
            opt.zero_grad()
            loss.backward()
            opt.step()
        with torch.no_grad():
            out = m.pose_from_raw(m.pose_decoder(m.pose_encoder(m.pose_features(new))))
        dot = (out[:, 3:].double() * new[:, 3:]).sum(dim=1).abs().clamp(max=1.0)
        errors[rotation] = torch.rad2deg(2 * torch.acos(dot))
    quat, six = errors["quat"], errors["6d"]
    print(f"held-out rotation error, mean / 95th percentile: quat {quat.mean():.1f} / {quat.quantile(0.95):.1f} deg, "
          f"6d {six.mean():.1f} / {six.quantile(0.95):.1f} deg")  # docs/autoencoders.md quotes them (pytest -s)
    assert six.mean() < 0.6 * quat.mean(), (six.mean(), quat.mean())  # here 4.4 against 11.1 deg
    assert six.quantile(0.95) < 0.5 * quat.quantile(0.95), (six.quantile(0.95), quat.quantile(0.95))  # 8.9 / 40.7


def _train_args(*argv: str) -> argparse.Namespace:
    """What the real ``train`` parser makes of ``argv``."""
    parser = argparse.ArgumentParser()
    train_cmd.register(parser.add_subparsers(dest="command"))
    return parser.parse_args(["train", *argv])


def test_rotation_is_ae2s_option_only() -> None:
    with pytest.raises(InputError, match="--rotation sets AE2's pose decoder: give it to train ae2"):
        train_cmd.run(_train_args("ae1", "--data", "x", "--rotation", "6d"))


def test_init_from_starts_a_new_run_at_the_checkpoints_weights(data: dict[str, Path], tmp_path: Path) -> None:
    """--init-from: the warm-started model is the checkpoint's, weights and normalisation; the run records it,
    trains on from there (its first epoch scores below the checkpoint's third) under its own schedule, and resumes."""
    from grammargrasp.models import fresh_model
    from grammargrasp.train.jobs import warm_start

    kw = dict(data=str(data["targets"]), latent=6, patience=50, **TINY)
    first = train_ae1(AE1Config(out=str(tmp_path / "first"), epochs=6, **kw))
    arch = ckpt.read_sidecar(first.checkpoint)["architecture"]
    fresh = fresh_model(TargetAEConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in arch.items()}),
                        torch.Generator().manual_seed(1))
    record = warm_start(fresh, "ae1", str(tmp_path / "first"))
    saved = load_file(first.checkpoint)
    assert saved.keys() == fresh.state_dict().keys()
    assert all(torch.equal(saved[k], v) for k, v in fresh.state_dict().items())  # vector_mean/std included
    assert record["init_from"]["weights_sha256"] == ckpt.read_sidecar(first.checkpoint)["weights_sha256"]

    tail = dict(kw, lr=3e-4, lr_schedule="cosine", init_from=str(tmp_path / "first"))
    warm = train_ae1(AE1Config(out=str(tmp_path / "tail"), epochs=2, **tail))
    val = {name: [float(r.split(",")[2]) for r in (tmp_path / name / "log.csv").read_text().splitlines()[1:]]
           for name in ("first", "tail")}
    assert val["tail"][0] < val["first"][2] < val["first"][0]  # a fresh run with this seed is "first"
    side = ckpt.read_sidecar(warm.checkpoint)
    assert side["init_from"]["epoch"] == first.best_epoch and side["training"]["init_from"] == tail["init_from"]
    assert side["normalisation"]["vector_mean"] == ckpt.read_sidecar(first.checkpoint)["normalisation"]["vector_mean"]
    again = train_ae1(AE1Config(out=str(tmp_path / "tail"), epochs=2, **tail), resume=True)  # nothing left to run
    assert again.epochs_run == 2 and load_file(again.checkpoint).keys() == saved.keys()


def test_init_from_refuses_another_architecture_a_missing_checkpoint_and_ae3(data: dict[str, Path],
                                                                             tmp_path: Path) -> None:
    kw = dict(data=str(data["targets"]), latent=6, epochs=1, **TINY)
    train_ae1(AE1Config(out=str(tmp_path / "a"), **kw))
    with pytest.raises(InputError, match=r"differs from this run's in latent \(6 there, 5 here\)"):
        train_ae1(AE1Config(out=str(tmp_path / "b"), init_from=str(tmp_path / "a"), **{**kw, "latent": 5}))
    with pytest.raises(InputError, match="no such checkpoint"):
        train_ae1(AE1Config(out=str(tmp_path / "c"), init_from=str(tmp_path / "nothing"), **kw))
    assert not (tmp_path / "b" / "ae1.safetensors").exists() and not (tmp_path / "c").exists()
    with pytest.raises(InputError, match="--init-from starts AE1 or AE2"):
        train_cmd.run(_train_args("ae3", "--data", "t.h5", "--fingertips", "f.h5", "--init-from", "x"))


def test_an_ae2_warm_starts_from_the_ae2_inside_an_ae3_checkpoint() -> None:
    from grammargrasp.train.jobs import warm_start

    shipped = Path(ckpt.__file__).parent / "weights" / "ae3.safetensors"
    model, side = ckpt.load_model(shipped, "ae3")
    fresh = ckpt.build_model("ae2", side["architecture"]["ae2"])
    warm_start(fresh, "ae2", str(shipped))
    assert all(torch.equal(a, b) for a, b in zip(fresh.state_dict().values(), model.ae2.state_dict().values(),
                                                 strict=True))
