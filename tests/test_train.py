"""Training, checkpoints, resume, evaluation and bad input, on tiny synthetic HDF5 datasets that follow
docs/formats.md exactly (random boxes as voxels)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from grammargrasp import checkpoint as ckpt
from grammargrasp.commands import evaluate as evaluate_cmd
from grammargrasp.commands import train as train_cmd
from grammargrasp.errors import InputError
from grammargrasp.metrics import evaluate_checkpoint
from grammargrasp.train import (
    AE1Config,
    AE2Config,
    AE3Config,
    load_fingertips,
    load_targets,
    split_by_group,
    train_ae1,
    train_ae2,
    train_ae3,
)
from grammargrasp.train.bench import random_boxes

torch.set_num_threads(1)
N = 8
TINY = dict(channels=(2, 4, 4), hidden=16, batch_size=8, threads=1)


def _common_attrs(f: h5py.File, kind: str, n: int) -> None:
    f.attrs.update({"format_version": 1, "kind": kind, "config": json.dumps({"synthetic": True}), "seed": 0,
                    "versions": json.dumps({"numpy": np.__version__}), "git_revision": "test",
                    "grid_n": n, "extent": 0.12 if kind == "targets" else 0.04})


def write_targets(path: Path, parts: int = 10, per_part: int = 3, n: int = N, seed: int = 0,
                  drop: str | None = None) -> Path:
    rng = np.random.default_rng(seed)
    s = parts * per_part
    vox = random_boxes(s, n, rng)
    mass = vox.reshape(s, -1).sum(1) * 1e-3 + 0.01
    phys = np.column_stack([mass, rng.normal(0, 0.005, (s, 3)), np.sort(rng.uniform(1e-6, 1e-4, (s, 3)), 1),
                            np.full(s, 0.4)])
    env = np.column_stack([rng.uniform(20, 80, s), rng.uniform(10, 35, s), rng.uniform(0, 800, s)])
    q = rng.normal(size=(s, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= np.where(q[:, :1] < 0, -1, 1)
    arrays = {
        "parts/class_id": rng.integers(0, 24, parts).astype(np.int16),
        "parts/stock_edge": rng.uniform(0.04, 0.075, parts),
        "parts/params": np.full((parts, 8), np.nan),
        "samples/part_index": np.repeat(np.arange(parts), per_part).astype(np.int64),
        "samples/voxels": vox, "samples/physical": phys, "samples/environment": env,
        "samples/transform": np.tile(np.eye(4), (s, 1, 1)), "samples/rotation": q,
        "samples/scale": np.ones(s), "samples/translation": np.zeros((s, 3)),
    }
    arrays["samples/label"] = arrays["parts/class_id"][arrays["samples/part_index"]]
    with h5py.File(path, "w") as f:
        _common_attrs(f, "targets", n)
        f.attrs.update({"class_names": json.dumps([f"c{i}" for i in range(24)]),
                        "physical_names": json.dumps(["mass_kg", "com_x_m", "com_y_m", "com_z_m", "I1_kgm2",
                                                      "I2_kgm2", "I3_kgm2", "mu"]),
                        "environment_names": json.dumps(["relative_humidity_pct", "temperature_C",
                                                         "irradiance_W_m2"]),
                        "param_names": json.dumps({})})
        for k, v in arrays.items():
            if k != drop:
                f.create_dataset(k, data=v, compression="gzip", track_times=False)
    return path


def kill_in_validation(monkeypatch: pytest.MonkeyPatch, call: int) -> None:
    """Make the training loop's ``call``-th validation raise KeyboardInterrupt: a kill during that epoch, whose
    state is never written. ``monkeypatch.undo()`` or a fresh test restores the loop."""
    from grammargrasp.train import loop

    real_validate = loop.validate
    calls = {"n": 0}

    def killed(job, batch_size):  # noqa: ANN001, ANN202 - the loop's own signature
        calls["n"] += 1
        if calls["n"] == call:
            raise KeyboardInterrupt
        return real_validate(job, batch_size)

    monkeypatch.setattr(loop, "validate", killed)


def write_fingertips(path: Path, designs: int = 10, per_design: int = 3, n: int = N, seed: int = 1) -> Path:
    rng = np.random.default_rng(seed)
    s = designs * per_design
    q = rng.normal(size=(s, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q *= np.where(q[:, :1] < 0, -1, 1)
    arrays = {
        "designs/family": rng.integers(0, 5, designs).astype(np.int16),
        "designs/params": rng.uniform(0, 0.01, (designs, 4)),
        "designs/perturbation": rng.normal(0, 1e-4, (designs, 6)),
        "designs/friction": np.full(designs, 0.8),
        "designs/voxels": random_boxes(designs, n, rng),
        "samples/design_index": np.repeat(np.arange(designs), per_design).astype(np.int64),
        "samples/pose": np.column_stack([rng.normal(0, 0.03, (s, 3)), q]),
    }
    with h5py.File(path, "w") as f:
        _common_attrs(f, "fingertips", n)
        f.attrs["family_names"] = json.dumps(["flat", "v_groove", "concave", "convex", "ridges"])
        for k, v in arrays.items():
            f.create_dataset(k, data=v, compression="gzip", track_times=False)
    return path


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("data")
    return {"targets": write_targets(d / "t.h5"), "fingertips": write_fingertips(d / "f.h5")}


@pytest.fixture(scope="module")
def trained(data: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("runs")
    r1 = train_ae1(AE1Config(data=str(data["targets"]), out=str(d / "ae1"), epochs=2, latent=6, **TINY))
    r2 = train_ae2(AE2Config(data=str(data["fingertips"]), out=str(d / "ae2"), epochs=2, latent=8, pose_latent=3,
                             **TINY))
    r3 = train_ae3(AE3Config(data=str(data["targets"]), fingertips=str(data["fingertips"]), ae1=str(r1.checkpoint),
                             ae2=str(r2.checkpoint), out=str(d / "ae3"), epochs=2, latent=5, batch_size=8,
                             hidden=(12,), threads=1))
    return {"ae1": r1.checkpoint, "ae2": r2.checkpoint, "ae3": r3.checkpoint}


def test_split_is_by_part_seeded_and_complete() -> None:
    groups = np.repeat(np.arange(20), 4)
    a = split_by_group(groups, 0.2, 0.1, seed=3)
    b = split_by_group(groups, 0.2, 0.1, seed=3)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    parts = {k: set(groups[v]) for k, v in a.items()}
    assert not (parts["train"] & parts["val"]) and not (parts["train"] & parts["test"])
    assert not (parts["val"] & parts["test"])
    assert sorted(np.concatenate(list(a.values()))) == list(range(80))
    assert (len(parts["val"]), len(parts["test"])) == (4, 2)
    with pytest.raises(InputError, match="empty split"):
        split_by_group(np.array([0, 0, 1]), 0.1, 0.1, seed=0)


def test_training_writes_checkpoint_log_and_metrics(trained: dict[str, Path]) -> None:
    for kind, path in trained.items():
        side = json.loads(path.with_suffix(".json").read_text())
        assert side["format_version"] == ckpt.FORMAT_VERSION and side["kind"] == kind
        assert "normalisation" in side and "training" in side and side["metrics"]
        rows = (path.parent / "log.csv").read_text().strip().splitlines()
        assert len(rows) == 3 and rows[0].startswith("epoch,train_loss,val_loss")
    assert 0.0 <= json.loads(trained["ae3"].with_suffix(".json").read_text())["metrics"]["latent_accuracy"] <= 1


def test_ae3_keeps_ae1_and_ae2_frozen(trained: dict[str, Path]) -> None:
    gz, _ = ckpt.load_grammarizer(trained["ae3"])
    for kind in ("ae1", "ae2"):
        frozen = load_file(trained[kind])
        for k, v in getattr(gz, kind).state_dict().items():
            assert torch.equal(v, frozen[k]), (kind, k)


@pytest.mark.parametrize("kind", ["ae1", "ae2", "ae3"])
def test_save_load_round_trip_is_exact(kind: str, trained: dict[str, Path], data: dict[str, Path],
                                       tmp_path: Path) -> None:
    model, _ = ckpt.load_model(trained[kind], kind)
    again = ckpt.save_model(tmp_path / f"{kind}.safetensors", kind, model, {"training": {}})
    loaded, _ = ckpt.load_model(again, kind)
    t, f = load_targets(data["targets"]), load_fingertips(data["fingertips"])
    rows = torch.arange(6)
    with torch.no_grad():
        if kind == "ae1":
            outs = [m.decode(m.encode(t.voxels[rows], t.physical[rows], t.environment[rows])) for m in (model, loaded)]
        elif kind == "ae2":
            outs = [m.decode(m.encode(f.voxels(rows), f.pose[rows])) for m in (model, loaded)]
        else:
            args = (t.voxels[rows], t.physical[rows], t.environment[rows], f.voxels(rows), f.pose[rows])
            outs = [(m.encode(*args), m.decode_pose(m.encode(*args))) for m in (model, loaded)]
    for a, b in zip(*outs, strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


@pytest.mark.parametrize("kind", ["ae1", "ae3"])
def test_one_model_saved_again_and_again_gives_the_same_bytes(kind: str, trained: dict[str, Path],
                                                               tmp_path: Path) -> None:
    # safetensors orders its metadata from a hash map; before checkpoint.canonical, 3 keys came out in
    # another order from one save to the next, and so did the sidecar's weights_sha256
    model, _ = ckpt.load_model(trained[kind], kind)
    files = [ckpt.save_model(tmp_path / f"{i}.safetensors", kind, model, {"training": {}}).read_bytes()
             for i in range(12)]
    assert all(f == files[0] for f in files)
    n = int.from_bytes(files[0][:8], "little")
    assert n % 8 == 0
    header = json.loads(files[0][8 : 8 + n])
    assert list(header["__metadata__"]) == sorted(header["__metadata__"])
    again, _ = ckpt.load_model(tmp_path / "0.safetensors", kind)
    for (k, a), (k2, b) in zip(model.state_dict().items(), again.state_dict().items(), strict=True):
        assert k == k2 and torch.equal(a, b), k


def test_resume_is_bit_identical(data: dict[str, Path], tmp_path: Path) -> None:
    kw = dict(data=str(data["targets"]), latent=6, patience=50, **TINY)
    full = train_ae1(AE1Config(out=str(tmp_path / "full"), epochs=4, **kw))
    train_ae1(AE1Config(out=str(tmp_path / "cut"), epochs=2, **kw))
    halfway = load_file(tmp_path / "cut" / "last.safetensors")
    assert any(not torch.equal(v, load_file(tmp_path / "full" / "last.safetensors")[k]) for k, v in halfway.items())
    with pytest.raises(InputError, match="--resume"):
        train_ae1(AE1Config(out=str(tmp_path / "cut"), epochs=4, **kw))
    resumed = train_ae1(AE1Config(out=str(tmp_path / "cut"), epochs=4, **kw), resume=True)
    assert resumed.epochs_run == full.epochs_run == 4 and resumed.best_epoch == full.best_epoch
    for name in ("last.safetensors", "ae1.safetensors"):
        a, b = load_file(tmp_path / "full" / name), load_file(tmp_path / "cut" / name)
        assert a.keys() == b.keys()
        for k in a:
            assert torch.equal(a[k], b[k]), (name, k)
    logs = [(tmp_path / d / "log.csv").read_text().splitlines() for d in ("full", "cut")]
    strip = [[",".join(r.split(",")[:-2]) for r in rows] for rows in logs]  # timing columns differ
    assert strip[0] == strip[1]
    with pytest.raises(InputError, match="another configuration"):
        train_ae1(AE1Config(out=str(tmp_path / "cut"), epochs=5, **{**kw, "data": kw["data"]}, vector_weight=2.0),
                  resume=True)


def test_bad_checkpoints_are_input_errors(trained: dict[str, Path], tmp_path: Path) -> None:
    src = trained["ae1"]
    bad = tmp_path / "ae1.safetensors"
    bad.write_bytes(src.read_bytes()[:-100])
    (tmp_path / "ae1.json").write_text(src.with_suffix(".json").read_text())
    with pytest.raises(InputError, match="SHA-256"):
        ckpt.load_model(bad, "ae1")
    with pytest.raises(InputError, match="grid"):
        ckpt.load_model(src, "ae1", {"target": 16})
    with pytest.raises(InputError, match="checkpoint of ae1, expected ae2"):
        ckpt.load_model(src, "ae2")
    side = json.loads(src.with_suffix(".json").read_text())
    (tmp_path / "ae1.json").write_text(json.dumps({**side, "format_version": 99}))
    with pytest.raises(InputError, match="format_version"):
        ckpt.load_model(bad, "ae1")
    with pytest.raises(InputError, match="not found"):
        ckpt.load_model(tmp_path / "nothing.safetensors", "ae1")
    # weights that hash right but are not safetensors
    junk = b"not a safetensors file"
    bad.write_bytes(junk)
    import hashlib

    (tmp_path / "ae1.json").write_text(json.dumps({**side, "weights_sha256": hashlib.sha256(junk).hexdigest()}))
    with pytest.raises(InputError, match="cannot load"):
        ckpt.load_model(bad, "ae1")


def test_bad_datasets_are_input_errors(tmp_path: Path, data: dict[str, Path]) -> None:
    with pytest.raises(InputError, match="samples/physical"):
        load_targets(write_targets(tmp_path / "nophys.h5", drop="samples/physical"))
    with pytest.raises(InputError, match="kind"):
        load_targets(data["fingertips"])
    (tmp_path / "junk.h5").write_bytes(b"junk")
    with pytest.raises(InputError, match="HDF5"):
        load_targets(tmp_path / "junk.h5")
    tiny = write_targets(tmp_path / "tiny.h5", parts=2)
    with pytest.raises(InputError, match="empty split"):
        train_ae1(AE1Config(data=str(tiny), out=str(tmp_path / "r"), epochs=1, **TINY))


def test_evaluate_on_other_grid_and_empty_split(trained: dict[str, Path], tmp_path: Path) -> None:
    big = write_targets(tmp_path / "big.h5", parts=10, n=16)
    with pytest.raises(InputError, match="grid of 8"):
        evaluate_checkpoint("ae1", trained["ae1"], big)
    side = json.loads(trained["ae1"].with_suffix(".json").read_text())
    if side["training"]["test_fraction"] == 0:  # pragma: no cover - the fixture keeps a test split
        return
    no_test = tmp_path / "nt"
    train_ae1(AE1Config(data=side["training"]["data"], out=str(no_test), epochs=1, test_fraction=0.0, latent=6,
                        **TINY))
    with pytest.raises(InputError, match="test split"):
        evaluate_checkpoint("ae1", no_test, side["training"]["data"])


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["ae1", "ae2", "ae3"])
def test_evaluate_cli_summary_json_and_plot(kind: str, trained: dict[str, Path], data: dict[str, Path],
                                            tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    evaluate_cmd.register(sub)
    dataset = data["fingertips"] if kind == "ae2" else data["targets"]
    argv = ["evaluate", kind, "--checkpoint", str(trained[kind]), "--data", str(dataset), "--split", "val",
            "--json", str(tmp_path / "m.json"), "--plot", str(tmp_path / "p.png")]
    if kind == "ae3":
        argv += ["--fingertips", str(data["fingertips"])]
    args = parser.parse_args(argv)
    assert args.func(args) == 0
    m = json.loads((tmp_path / "m.json").read_text())
    key = {"ae1": "iou", "ae2": "pose_error_mm", "ae3": "latent_accuracy"}[kind]
    assert key in m and m["split"] == "val"
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"
    assert "split" in capsys.readouterr().out


def test_train_cli_smoke(data: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    train_cmd.register(sub)
    args = parser.parse_args(["train", "ae2", "--data", str(data["fingertips"]), "--epochs", "1", "--batch-size",
                              "8", "--latent", "20", "--threads", "1", "--out", str(tmp_path / "r")])
    assert args.func(args) == 0
    assert "best epoch 1" in capsys.readouterr().out
    args = parser.parse_args(["train", "ae3", "--data", str(data["targets"])])
    with pytest.raises(InputError, match="--fingertips"):
        args.func(args)


def test_trains_on_tiny_real_datasets(tmp_path: Path) -> None:
    """The lead's target generator and the fingertip generator feed all three trainings."""
    from grammargrasp import targets
    from grammargrasp.fingertips import data as tips

    t = targets.generate_targets(tmp_path / "t.h5", targets.TargetConfig(parts=10, samples=20), seed=1,
                                 progress=False)
    f = tips.generate_fingertips(tmp_path / "f.h5", tips.FingertipDataConfig(count=10, poses_per_design=2),
                                 seed=1, progress=False)
    r1 = train_ae1(AE1Config(data=str(t), out=str(tmp_path / "ae1"), epochs=1, latent=6, **TINY))
    r2 = train_ae2(AE2Config(data=str(f), out=str(tmp_path / "ae2"), epochs=1, latent=8, pose_latent=3, **TINY))
    r3 = train_ae3(AE3Config(data=str(t), fingertips=str(f), ae1=str(r1.checkpoint), ae2=str(r2.checkpoint),
                             out=str(tmp_path / "ae3"), epochs=1, latent=5, hidden=(12,), batch_size=8, threads=1))
    gz, side = ckpt.load_grammarizer(r3.checkpoint)
    assert side["grid_n"] == {"target": 16, "fingertip": 16}
    td, fd = load_targets(t), load_fingertips(f)
    rows = torch.arange(3)
    z_c = gz.encode(td.voxels[rows].numpy(), td.physical[rows].numpy(), td.environment[rows].numpy(),
                    fd.voxels(rows).numpy(), fd.pose[rows].numpy())
    pose = gz.decode_pose(z_c)
    assert pose.shape == (3, 7) and np.isfinite(pose).all()
    np.testing.assert_allclose(np.linalg.norm(pose[:, 3:], axis=1), 1.0, rtol=1e-5)


@pytest.mark.parametrize("kind", ["ae1", "ae2"])
def test_bench_train_reports_both_rates(tmp_path: Path, kind: str) -> None:
    from grammargrasp.train import bench_train

    r = bench_train(kind, grid_n=8, batch_size=4, steps=1, rounds=1, threads=1, json_path=tmp_path / "b.json")
    saved = json.loads((tmp_path / "b.json").read_text())
    for key in ("loop_samples_per_s", "bare_samples_per_s", "loop_over_bare"):
        assert saved[key] == pytest.approx(r[key]) and r[key] > 0
    assert saved["allocator"] in ("keep", "system")
    assert saved["loop_minor_faults_per_sample"] >= 0
    assert 0 <= saved["loop_system_time_share"] <= 1


def test_a_run_saved_before_a_config_field_existed_resumes_when_the_field_is_at_its_default():
    """AE3 runs started before ``mask_schedule``/``mask_weight`` existed still resume (as unmasked runs)."""
    from dataclasses import replace

    from grammargrasp.train import AE3Config
    from grammargrasp.train.loop import _comparable, _same_config

    cfg = AE3Config(data="t.h5", fingertips="f.h5", ae1="ae1", ae2="ae2", out="ae3")
    old = {k: v for k, v in _comparable(cfg).items() if k not in ("mask_schedule", "mask_weight")}
    assert _same_config(old, cfg) and _same_config(_comparable(cfg), cfg)
    assert not _same_config(old, replace(cfg, mask_weight=0.7))  # a new field set away from its default
    assert not _same_config(old, replace(cfg, lr=cfg.lr * 2)) and not _same_config(None, cfg)
