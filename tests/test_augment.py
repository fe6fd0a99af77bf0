"""``train ae1 --augment``: the grid's 48 symmetries, what they do to a sample, and a training that draws them."""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file
from test_train import TINY, kill_in_validation, write_targets

from grammargrasp import checkpoint as ckpt
from grammargrasp.commands import train as train_cmd
from grammargrasp.errors import InputError
from grammargrasp.models import ae1_loss
from grammargrasp.train import AE1Config, load_targets, train_ae1
from grammargrasp.train import augment as A
from grammargrasp.train.jobs import _ae1_job, removed_material
from grammargrasp.train.loop import seeds
from grammargrasp.voxels import cell_centres

torch.set_num_threads(1)
EXTENT = 0.12


@pytest.fixture(scope="module")
def targets(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_targets(tmp_path_factory.mktemp("aug") / "t.h5")


def test_the_48_symmetries_are_the_cubes_group_and_24_of_them_turn() -> None:
    mats = [A.matrix(s) for s in A.SYMMETRIES]
    assert len(A.SYMMETRIES) == 48 and torch.equal(mats[0], torch.eye(3, dtype=torch.float64))
    keys = {tuple(m.flatten().tolist()) for m in mats}
    assert len(keys) == 48
    for a, b in itertools.product(mats, repeat=2):  # closed under composition: a group
        assert tuple((a @ b).flatten().tolist()) in keys
    for m in mats:
        torch.testing.assert_close(m @ m.T, torch.eye(3, dtype=torch.float64), rtol=0, atol=0)
    dets = [round(float(torch.linalg.det(A.matrix(s)))) for s in A.ROTATIONS]
    assert len(A.ROTATIONS) == 24 and set(dets) == {1} and A.ROTATIONS[0] == A.SYMMETRIES[0]
    assert sum(round(float(torch.linalg.det(m))) == -1 for m in mats) == 24
    assert A.symmetry_set("none") == A.SYMMETRIES[:1] and A.symmetry_set("symmetries") == A.SYMMETRIES
    with pytest.raises(ValueError, match="unknown augment"):
        A.symmetry_set("flips")


def _occupied_centres(grid: torch.Tensor) -> set[tuple[float, ...]]:
    c = torch.from_numpy(cell_centres(EXTENT, grid.shape[-1]))[grid.bool()]
    return {tuple(np.round(p, 9)) for p in c.numpy()}


def test_each_symmetry_moves_every_occupied_cell_and_the_centre_of_mass_by_its_matrix() -> None:
    rng = np.random.default_rng(3)
    n = 6
    grid = torch.from_numpy((rng.random((n, n, n)) < 0.3).astype(np.uint8))  # no symmetry of its own
    removed = torch.from_numpy((rng.random((n, n, n)) < 0.2).astype(np.uint8))
    com = torch.tensor([[0.011, -0.023, 0.037]], dtype=torch.float64)
    before = torch.from_numpy(cell_centres(EXTENT, n))[grid.bool()].numpy()
    seen = set()
    for s, sym in enumerate(A.SYMMETRIES):
        v, c, r = A.apply(grid[None], com, torch.tensor([s]), A.SYMMETRIES, removed[None])
        m = A.matrix(sym).numpy()
        assert _occupied_centres(v[0]) == {tuple(np.round(p, 9)) for p in before @ m.T}
        torch.testing.assert_close(c[0], A.matrix(sym) @ com[0], rtol=0, atol=1e-15)
        assert torch.equal(r[0], A.apply(removed[None], None, torch.tensor([s]), A.SYMMETRIES)[0][0])
        seen.add(v[0].numpy().tobytes())
    assert len(seen) == 48
    assert torch.equal(grid, grid.clone()) and com[0, 0] == 0.011  # the inputs are left as they were


def test_a_batch_turns_each_sample_by_its_own_symmetry() -> None:
    rng = np.random.default_rng(4)
    grids = torch.from_numpy((rng.random((5, 4, 4, 4)) < 0.4).astype(np.uint8))
    com = torch.from_numpy(rng.normal(0, 0.01, (5, 3)))
    which = torch.tensor([0, 7, 7, 23, 47])
    v, c = A.apply(grids, com, which, A.SYMMETRIES)
    for b in range(5):
        vb, cb = A.apply(grids[b : b + 1], com[b : b + 1], which[b : b + 1], A.SYMMETRIES)
        assert torch.equal(v[b], vb[0]) and torch.equal(c[b], cb[0])
    assert torch.equal(v[0], grids[0]) and not torch.equal(v[1], grids[1])
    with pytest.raises(ValueError, match="one symmetry index each"):
        A.apply(grids, com, which[:2], A.SYMMETRIES)


def test_an_augmented_epoch_visits_each_training_sample_once_and_its_loss_is_the_turned_samples(
        targets: Path) -> None:
    data = load_targets(targets)
    cfg = AE1Config(data=str(targets), out="unused", latent=6, augment="symmetries", feature_weight=1.0, **TINY)
    g_init, g_order, rng = seeds(cfg.seed)
    job = _ae1_job(cfg, data, torch.device("cpu"), g_init)
    items = job.draw(g_order, rng)
    plain = _ae1_job(AE1Config(data=str(targets), out="unused", latent=6, feature_weight=1.0, **TINY), data,
                     torch.device("cpu"), seeds(cfg.seed)[0])
    rows_plain = plain.draw(seeds(cfg.seed)[1], rng)
    assert items.shape == (len(rows_plain), 2) and rows_plain.ndim == 1
    assert sorted(items[:, 0].tolist()) == sorted(rows_plain.tolist())  # the training split, each sample once
    assert 0 <= int(items[:, 1].min()) and int(items[:, 1].max()) < 48 and len(set(items[:, 1].tolist())) > 1
    batch = items[:8]
    got, _ = job.loss(batch)
    rows, which = batch[:, 0], batch[:, 1]
    removed = removed_material(data)[rows]
    v, com, r = A.apply(data.voxels[rows], data.physical[rows][:, 1:4], which, A.SYMMETRIES, removed)
    p = data.physical[rows].clone()
    p[:, 1:4] = com
    want, _ = ae1_loss(job.model, v, p, data.environment[rows], pos_weight=job.info["pos_weight"], removed=r,
                       feature_weight=1.0)
    torch.testing.assert_close(got, want, rtol=0, atol=0)
    unturned, _ = job.loss(rows)  # validation's 1-d rows are never turned
    assert not torch.equal(got, unturned)


def test_an_augmented_run_records_its_option_and_resumes_bit_identically(targets: Path, tmp_path: Path,
                                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    kw = dict(data=str(targets), latent=6, patience=50, augment="rotations", **TINY)
    train_ae1(AE1Config(out=str(tmp_path / "full"), epochs=3, **kw))
    _, side = ckpt.load_model(tmp_path / "full" / "ae1.safetensors", "ae1")
    assert side["training"]["augment"] == "rotations"
    kill_in_validation(monkeypatch, 2)
    with pytest.raises(KeyboardInterrupt):
        train_ae1(AE1Config(out=str(tmp_path / "cut"), epochs=3, **kw))
    monkeypatch.undo()
    with pytest.raises(InputError, match="another configuration"):
        train_ae1(AE1Config(out=str(tmp_path / "cut"), epochs=3, **{**kw, "augment": "symmetries"}), resume=True)
    train_ae1(AE1Config(out=str(tmp_path / "cut"), epochs=3, **kw), resume=True)
    for name in ("last.safetensors", "ae1.safetensors"):
        a, b = load_file(tmp_path / "full" / name), load_file(tmp_path / "cut" / name)
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a), name
    train_ae1(AE1Config(out=str(tmp_path / "plain"), epochs=3, **{**kw, "augment": "none"}))
    a, b = load_file(tmp_path / "full" / "ae1.safetensors"), load_file(tmp_path / "plain" / "ae1.safetensors")
    assert any(not torch.equal(a[k], b[k]) for k in a)


def test_augment_is_checked_and_is_ae1s_option_only(targets: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="augment .--augment. must be one of none, rotations, symmetries"):
        AE1Config(data="x", augment="mirror")
    parser = argparse.ArgumentParser()
    train_cmd.register(parser.add_subparsers())
    args = parser.parse_args(["train", "ae2", "--data", "f.h5", "--augment", "rotations"])
    with pytest.raises(InputError, match="turns AE1's target samples: give it to train ae1"):
        args.func(args)
    args = parser.parse_args(["train", "ae1", "--data", str(targets), "--epochs", "1", "--batch-size", "8",
                              "--latent", "6", "--threads", "1", "--channels", "2,4,4", "--augment", "symmetries",
                              "--out", str(tmp_path / "r")])
    assert args.func(args) == 0
    _, side = ckpt.load_model(tmp_path / "r" / "ae1.safetensors", "ae1")
    assert side["training"]["augment"] == "symmetries"
