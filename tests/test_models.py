"""AE1 / AE2 / AE3 / Grammarizer: shapes, positional slots, losses against hand-computed values, metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from grammargrasp import metrics
from grammargrasp.models import (
    FingertipAEConfig,
    FusionAEConfig,
    Grammarizer,
    TargetAE,
    TargetAEConfig,
    ae3_loss,
    fresh_model,
    pose_loss,
    voxel_loss,
)

torch.set_num_threads(1)
TINY = dict(channels=(2, 4, 4), hidden=16)


def _models(n: int = 8, seed: int = 0) -> Grammarizer:
    g = torch.Generator().manual_seed(seed)
    return Grammarizer(*(fresh_model(c, g) for c in (
        TargetAEConfig(grid_n=n, latent=6, vector_hidden=8, **TINY),
        FingertipAEConfig(grid_n=n, latent=8, pose_latent=3, pose_hidden=8, **TINY),
        FusionAEConfig(target_latent=6, fingertip_latent=8, latent=5, hidden=(12,)))))


def test_fresh_model_builds_the_configs_model_and_its_weights_depend_on_the_seed_only() -> None:
    config = TargetAEConfig(grid_n=8, latent=6, vector_hidden=8, **TINY)
    a, b, c = (fresh_model(config, torch.Generator().manual_seed(s)) for s in (3, 3, 4))
    assert type(a) is TargetAE and a.config == config
    assert all(torch.equal(x, y) for x, y in zip(a.state_dict().values(), b.state_dict().values(), strict=True))
    assert any(not torch.equal(x, y) for x, y in zip(a.parameters(), c.parameters(), strict=True))
    with pytest.raises(TypeError, match="no model is built from a dict"):
        fresh_model({}, torch.Generator())


def _inputs(b: int, n: int, seed: int = 0) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    tv = (torch.rand(b, n, n, n, generator=g) > 0.7).to(torch.uint8)
    gv = (torch.rand(b, n, n, n, generator=g) > 0.7).to(torch.uint8)
    phys = torch.rand(b, 8, generator=g, dtype=torch.float64)
    env = torch.rand(b, 3, generator=g, dtype=torch.float64)
    q = F.normalize(torch.randn(b, 4, generator=g, dtype=torch.float64), dim=1)
    q = q * torch.where(q[:, :1] < 0, -1.0, 1.0)
    pose = torch.cat([0.05 * torch.randn(b, 3, generator=g, dtype=torch.float64), q], dim=1)
    return tv, phys, env, gv, pose


@pytest.mark.parametrize("n", [8, 16, 32])
def test_shapes_of_every_encode_and_decode(n: int) -> None:
    gz = _models(n)
    tv, phys, env, gv, pose = _inputs(2, n)
    z_t = gz.ae1.encode(tv, phys, env)
    assert z_t.shape == (2, 6)
    prob, p_hat, e_hat = gz.ae1.decode(z_t)
    assert prob.shape == (2, n, n, n) and p_hat.shape == (2, 8) and e_hat.shape == (2, 3)
    z_g = gz.ae2.encode(gv, pose)
    assert z_g.shape == (2, 8)
    gprob, pose_hat = gz.ae2.decode(z_g)
    assert gprob.shape == (2, n, n, n) and pose_hat.shape == (2, 7)
    z_c = gz.ae3.encode(torch.cat([z_t, z_g], 1))
    assert z_c.shape == (2, 5) and gz.ae3.decode(z_c).shape == (2, 14)
    d = gz.decode(gz.encode(tv, phys, env, gv, pose))
    assert d.target_voxels.shape == (2, n, n, n) and d.fingertip_voxels.shape == (2, n, n, n)
    assert d.z_t.shape == (2, 6) and d.z_g.shape == (2, 8) and d.pose.shape == (2, 7)


def test_grammarizer_numpy_in_numpy_out_and_pose_fast_path() -> None:
    gz = _models()
    inputs = [x.numpy() for x in _inputs(3, 8)]
    z_c = gz.encode(*inputs)
    assert isinstance(z_c, np.ndarray) and z_c.shape == (3, 5) and z_c.dtype == np.float32
    d = gz.decode(z_c)
    assert isinstance(d.pose, np.ndarray)
    np.testing.assert_array_equal(gz.decode_pose(z_c), d.pose)
    light = gz.decode(z_c, voxels=False)
    assert light.target_voxels is None and light.fingertip_voxels is None
    for name in ("pose", "physical", "environment", "z_t", "z_g"):
        np.testing.assert_array_equal(getattr(light, name), getattr(d, name))
    z_t, z_g = gz.encode_parts(*inputs)
    assert isinstance(z_t, np.ndarray) and z_t.shape == (3, 6) and z_g.shape == (3, 8)
    q = d.pose[:, 3:]
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, rtol=1e-6)
    assert (q[:, 0] >= 0).all()


def test_positional_constraint_fixed_slots() -> None:
    gz = _models()
    tv, phys, env, gv, pose = _inputs(4, 8)
    z_c = gz.encode(tv, phys, env, gv, pose)
    z_hat = gz.ae3.decode(z_c)  # (B, m_T + m_G)
    d = gz.decode(z_c)
    torch.testing.assert_close(d.z_t, z_hat[:, :6], rtol=0, atol=0)
    torch.testing.assert_close(d.z_g, z_hat[:, 6:], rtol=0, atol=0)
    torch.testing.assert_close(d.target_voxels, gz.ae1.decode(z_hat[:, :6])[0], rtol=0, atol=0)
    torch.testing.assert_close(d.pose, gz.ae2.decode_pose(z_hat[:, 6:]), rtol=0, atol=0)
    z_t, z_g = gz.ae3.split(torch.cat([torch.zeros(2, 6), torch.ones(2, 8)], 1))
    assert (z_t == 0).all() and (z_g == 1).all()


def test_ae2_pose_lives_in_the_last_slots() -> None:
    ae2 = _models().ae2
    z = ae2.encode(*_inputs(2, 8)[3:])
    with torch.no_grad():
        changed_shape = z.clone()
        changed_shape[:, :5] += 1.0  # F_G slots
        changed_pose = z.clone()
        changed_pose[:, 5:] += 1.0  # F_p slots
        torch.testing.assert_close(ae2.decode_pose(changed_shape), ae2.decode_pose(z), rtol=0, atol=0)
        torch.testing.assert_close(ae2.decode(changed_pose)[0], ae2.decode(z)[0], rtol=0, atol=0)


def test_ae2_encoding_is_blind_to_the_quaternion_sign() -> None:
    ae2 = _models().ae2
    gv, pose = _inputs(3, 8)[3:]
    flipped = pose.clone()
    flipped[:, 3:] *= -1
    torch.testing.assert_close(ae2.encode(gv, flipped), ae2.encode(gv, pose), rtol=0, atol=1e-6)


def test_seeded_init_is_reproducible_and_seed_dependent() -> None:
    a, b, c = _models(seed=3), _models(seed=3), _models(seed=4)
    for (k, x), y in zip(a.state_dict().items(), b.state_dict().values(), strict=True):
        assert torch.equal(x, y), k
    assert any(not torch.equal(x, z) for x, z in zip(a.parameters(), c.parameters(), strict=True))


def test_voxel_loss_by_hand() -> None:
    logits = torch.tensor([[0.0, 2.0]])
    target = torch.tensor([[1, 0]], dtype=torch.uint8)
    want = (2.0 * math.log(2.0) + math.log(1.0 + math.exp(2.0))) / 2  # pos_weight 2 on the occupied cell
    assert voxel_loss(logits, target, pos_weight=2.0).item() == pytest.approx(want, rel=1e-6)


def test_pose_loss_by_hand_and_sign_invariant() -> None:
    truth = torch.tensor([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]])
    raw = torch.tensor([[1.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0]])  # 1 off in x, quaternion right after normalising
    assert pose_loss(raw, truth).item() == pytest.approx(1.0 / 7.0)
    flipped = raw.clone()
    flipped[0, 3] = -2.0  # -q is the same rotation
    assert pose_loss(flipped, truth).item() == pytest.approx(1.0 / 7.0)
    turned = torch.tensor([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0]])  # 180 deg about z: |q - q^|^2 = 2
    assert pose_loss(turned, truth).item() == pytest.approx(2.0 / 7.0)


def test_ae3_loss_is_eq18_of_its_terms() -> None:
    gz = _models()
    tv, phys, env, gv, pose = _inputs(5, 8)
    z_t, z_g = gz.encode_parts(tv, phys, env, gv, pose)
    z_gt = torch.cat([z_t, z_g], 1)
    gz.ae3.set_normalisation(z_gt.mean(0), z_gt.std(0))
    total, parts = ae3_loss(gz.ae3, gz.ae2, z_gt, pose, alpha=0.3, beta=2.0)
    zn = ((z_gt - z_gt.mean(0)) / z_gt.std(0)).detach().numpy()
    zn_hat = gz.ae3.decoder(gz.ae3.encoder(torch.from_numpy(zn))).detach().numpy()
    err = (zn - zn_hat) ** 2
    assert parts["recon"].item() == pytest.approx(err.mean(), rel=1e-5)
    assert parts["latent_t"].item() == pytest.approx(err[:, :6].mean(), rel=1e-5)
    assert parts["latent_g"].item() == pytest.approx(err[:, 6:].mean(), rel=1e-5)
    z_g_hat = (torch.from_numpy(zn_hat) * gz.ae3.z_std + gz.ae3.z_mean)[:, 6:]
    want_pose = pose_loss(gz.ae2.pose_decoder(z_g_hat[:, 5:]), gz.ae2.normalise_pose(pose))
    assert parts["pose"].item() == pytest.approx(want_pose.item(), rel=1e-5)
    want = parts["recon"] + 0.3 * (parts["latent_g"] + parts["latent_t"]) + 2.0 * parts["pose"]
    assert total.item() == pytest.approx(want.item(), rel=1e-6)


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="latent"):
        FusionAEConfig(target_latent=4, fingertip_latent=4, latent=8)
    with pytest.raises(ValueError, match="grid_n"):
        TargetAEConfig(grid_n=12)
    with pytest.raises(ValueError, match="pose_latent"):
        FingertipAEConfig(latent=8, pose_latent=8)


# --- metrics with known answers --------------------------------------------------------------------


def test_iou_and_pose_errors_known_values() -> None:
    t = torch.zeros(1, 4, 4, 4, dtype=torch.uint8)
    t[0, :2] = 1  # 32 cells
    p = torch.zeros(1, 4, 4, 4)
    p[0, 1:3] = 0.9  # 32 cells, 16 shared
    assert metrics.iou(p, t).item() == pytest.approx(16 / 48)
    assert metrics.iou(torch.zeros(1, 2, 2, 2), torch.zeros(1, 2, 2, 2)).item() == 1.0
    c = math.cos(math.radians(45)), math.sin(math.radians(45))
    truth = torch.tensor([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]], dtype=torch.float64)
    pred = torch.tensor([[0.003, 0.004, 0.0, c[0], 0.0, 0.0, c[1]]], dtype=torch.float64)  # 5 mm, 90 deg
    mm, deg = metrics.pose_errors(pred, truth)
    assert mm.item() == pytest.approx(5.0) and deg.item() == pytest.approx(90.0)
    assert metrics.within(torch.tensor([1.04, 1.06, 0.01]), torch.tensor([1.0, 1.0, 0.0]),
                          torch.tensor([1.0, 1.0, 1.0])).tolist() == [True, False, True]


class _Perfect(TargetAE):
    """AE1 stand-in that returns its input exactly, except for ``flip`` voxels of sample 0."""

    def __init__(self, n: int, flip: int = 0) -> None:
        super().__init__(TargetAEConfig(grid_n=n, latent=1, **TINY))
        self.flip = flip

    def encode(self, voxels, physical, environment):
        self._x = (voxels.float(), physical.float(), environment.float())
        return torch.zeros(len(voxels), 1)

    def decode(self, z):
        v, p, e = (x.clone() for x in self._x)
        v.view(len(v), -1)[0, : self.flip] = 1 - v.view(len(v), -1)[0, : self.flip]
        return v, p, e


def test_evaluate_ae1_known_answer() -> None:
    tv, phys, env, _, _ = _inputs(2, 8)
    tv[:] = 0
    tv[:, :4] = 1  # 256 occupied cells of 512 per sample
    out = metrics.evaluate_ae1(_Perfect(8), tv, phys, env)
    assert out["voxel_accuracy"] == 1.0 and out["iou"] == 1.0 and out["vector_accuracy"] == 1.0
    assert out["mass_rel_error"] == pytest.approx(0.0, abs=1e-7)
    out = metrics.evaluate_ae1(_Perfect(8, flip=64), tv, phys, env)  # 64 occupied cells emptied in sample 0
    assert out["voxel_accuracy"] == pytest.approx(1 - 64 / 1024)
    assert out["iou"] == pytest.approx((192 / 256 + 1.0) / 2)
