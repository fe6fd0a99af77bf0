"""Fingertip designs: geometry contracts (docs/formats.md), perturbation, poses, dataset round trip."""

from __future__ import annotations

import argparse

import h5py
import numpy as np
import pytest
import trimesh

from grammargrasp import voxels as vx
from grammargrasp.errors import InputError
from grammargrasp.fingertips import (
    FAMILIES,
    FAMILY_NAMES,
    FINGERTIP_EXTENT,
    MAX_AMPLITUDE,
    MAX_PARAMS,
    MOUNT_Y,
    N_MODES,
    Fingertip,
    collision_boxes,
    default_fingertip,
    perturbation_field,
    sample_fingertip,
    sample_perturbation,
)
from grammargrasp.fingertips.data import (
    FingertipDataConfig,
    generate_fingertips,
    load_fingertip,
    make_chunk,
    resolve_fingertip,
)
from grammargrasp.fingertips.design import SURFACE_SPACING, surface_grid
from grammargrasp.fingertips.poses import PoseDistribution, approach_quaternion, sample_poses
from grammargrasp.rotations import quat_to_matrix

HALF = FINGERTIP_EXTENT / 2


def designs(name: str) -> list[Fingertip]:
    """The family's reference design and two seeded random (perturbed) ones."""
    rng = np.random.default_rng(FAMILY_NAMES.index(name))
    return [default_fingertip(name)] + [sample_fingertip(rng, name) for _ in range(2)]


def as_trimesh(mesh: vx.Mesh) -> trimesh.Trimesh:
    return trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)


# --- geometry ------------------------------------------------------------------------------------


def test_registry_is_large_enough_and_ordered():
    assert len(FAMILIES) >= 6
    assert {"flat", "v_groove", "concave_cylinder", "convex_cylinder", "ridged", "pins"} <= set(FAMILIES)
    assert FAMILY_NAMES == tuple(FAMILIES)
    assert MAX_PARAMS == max(len(f.specs) for f in FAMILIES.values())
    for fam in FAMILIES.values():
        assert fam.param_names[:2] == ("width", "height")
        assert all(s.low <= s.high and s.doc for s in fam.specs)


@pytest.mark.parametrize("name", FAMILY_NAMES)
def test_mesh_is_watertight_outward_and_positive(name):
    for tip in designs(name):
        tm = as_trimesh(tip.mesh)
        assert tm.is_watertight and tm.is_winding_consistent
        props = vx.mass_properties(tip.mesh, 1000.0)
        assert props.volume > 0
        assert tm.volume == pytest.approx(props.volume, rel=1e-9)
        # mass properties agree with the heightfield's integral of thickness over the pad
        xs, zs, ys = surface_grid(tip)
        thick = np.trapezoid(np.trapezoid(MOUNT_Y - ys, zs, axis=1), xs)
        assert props.volume == pytest.approx(thick, rel=2e-3)


@pytest.mark.parametrize("name", FAMILY_NAMES)
def test_mesh_fits_the_fingertip_frame(name):
    for tip in designs(name):
        lo, hi = tip.mesh.bounds
        assert np.all(lo >= -HALF) and np.all(hi <= HALF)
        assert hi[1] == pytest.approx(MOUNT_Y)  # mount face
        assert lo[0] == pytest.approx(-tip.width / 2) and hi[0] == pytest.approx(tip.width / 2)
        assert lo[2] == pytest.approx(-tip.height / 2) and hi[2] == pytest.approx(tip.height / 2)
        assert 0.018 <= tip.width <= 0.022 and 0.020 <= tip.height <= 0.030
        # the mount face is flat and the contact surface faces -y: all vertices behind y < MOUNT_Y
        assert np.sum(np.isclose(tip.mesh.vertices[:, 1], MOUNT_Y)) > 4
        assert lo[1] < MOUNT_Y - 0.001


def test_params_by_name():
    tip = Fingertip("v_groove", {"depth": 0.002, "angle": 1.5, "along_z": 1.0, "height": 0.025, "width": 0.02})
    assert tip.params == (0.02, 0.025, 1.0, 1.5, 0.002)
    assert tip.param_dict["depth"] == 0.002
    with pytest.raises(InputError, match="missing"):
        Fingertip("v_groove", {"width": 0.02})


def test_flat_pad_contact_face_at_y0():
    tip = Fingertip("flat", (0.02, 0.025, 0.0))
    lo, hi = tip.mesh.bounds
    assert lo[1] == 0.0 and hi[1] == MOUNT_Y
    assert vx.mass_properties(tip.mesh, 1.0).volume == pytest.approx(0.02 * 0.025 * 0.010, rel=1e-12)
    occ = tip.voxels(16)  # 2.5 mm cells: the pad is exactly 8 x 4 x 10 cells
    assert occ.sum() == 8 * 4 * 10
    assert occ[:, 8:12, :].sum() == occ.sum()  # y cells [0, 0.010]


@pytest.mark.parametrize("name", FAMILY_NAMES)
def test_voxels_agree_with_the_mesh(name):
    for tip in designs(name)[:2]:
        mesh_vol = vx.mass_properties(tip.mesh, 1.0).volume
        for n, tol in ((16, 0.25), (32, 0.12)):
            occ = tip.voxels(n)
            assert occ.shape == (n, n, n) and occ.dtype == bool
            assert occ.sum() * (FINGERTIP_EXTENT / n) ** 3 == pytest.approx(mesh_vol, rel=tol)
        # cell by cell against the analytic solid, away from its boundary
        n = 32
        c = vx.cell_centres_1d(FINGERTIP_EXTENT, n)
        X, Y, Z = np.meshgrid(c, c, c, indexing="ij")
        w2, h2 = tip.width / 2, tip.height / 2
        s = tip.surface(np.clip(X, -w2, w2), np.clip(Z, -h2, h2))
        inside = (np.abs(X) <= w2) & (np.abs(Z) <= h2) & (s <= Y) & (Y <= MOUNT_Y)
        # "clear" cells: away from the pad's rim, and the surface stays on one side of the cell centre
        # within one sampling step (the mesh interpolates linearly between samples, e.g. at pin walls)
        clear = (np.abs(np.abs(X) - w2) > 1e-4) & (np.abs(np.abs(Z) - h2) > 1e-4)
        step = SURFACE_SPACING
        for dx in (-step, 0.0, step):
            for dz in (-step, 0.0, step):
                near = tip.surface(np.clip(X + dx, -w2, w2), np.clip(Z + dz, -h2, h2))
                clear &= (np.abs(Y - near) > 2e-4) & ((near <= Y) == (s <= Y))
        assert np.array_equal(occ[clear], inside[clear])


@pytest.mark.parametrize("name", FAMILY_NAMES)
def test_mirrored_mesh(name):
    tip = designs(name)[1]
    m, mm = tip.mesh, tip.mirrored()
    tm = as_trimesh(mm)
    assert tm.is_watertight and tm.is_winding_consistent
    assert vx.mass_properties(mm, 1.0).volume == pytest.approx(vx.mass_properties(m, 1.0).volume, rel=1e-12)
    flip = np.array([1.0, -1.0, 1.0])
    assert np.allclose(mm.bounds, np.sort(m.bounds * flip, axis=0))
    assert mm.bounds[0, 1] == pytest.approx(-MOUNT_Y)
    assert np.array_equal(tip.voxels(16, mirrored=True), vx.voxelize_mesh(mm, FINGERTIP_EXTENT, 16))


@pytest.mark.parametrize("name", ["flat", "pins", "v_groove"])
def test_collision_boxes_cover_the_voxels(name):
    tip = designs(name)[1]
    for mirrored in (False, True):
        occ = tip.voxels(16, mirrored=mirrored)
        centres, half = collision_boxes(tip, 16, mirrored=mirrored)
        assert centres.shape == half.shape and centres.shape[1] == 3 and np.all(half > 0)
        assert np.prod(2 * half, axis=1).sum() == pytest.approx(occ.sum() * (FINGERTIP_EXTENT / 16) ** 3)
        painted = vx.paint_boxes(vx.merge_boxes(occ), occ.shape)
        assert np.array_equal(painted, occ.astype(np.int64))
    # the opposite finger's boxes cover the mirror image: same volume, y extent negated
    c_plus, h_plus = collision_boxes(tip, 16)
    c_minus, h_minus = collision_boxes(tip, 16, mirrored=True)
    assert np.array_equal(tip.voxels(16, mirrored=True), tip.voxels(16)[:, ::-1])
    assert np.prod(h_plus, 1).sum() == pytest.approx(np.prod(h_minus, 1).sum())
    assert (c_plus - h_plus)[:, 1].min() == pytest.approx(-(c_minus + h_minus)[:, 1].max())
    assert np.all(c_plus[:, 1] + h_plus[:, 1] <= MOUNT_Y + 1e-12)  # behind the mount face
    assert np.all(c_minus[:, 1] - h_minus[:, 1] >= -MOUNT_Y - 1e-12)


# --- perturbation and sampling --------------------------------------------------------------------


def test_perturbation_is_bounded_and_seeded():
    x, z = np.meshgrid(np.linspace(-0.011, 0.011, 41), np.linspace(-0.015, 0.015, 51), indexing="ij")
    for seed in range(20):
        c = sample_perturbation(np.random.default_rng(seed))
        assert c.shape == (N_MODES,)
        assert np.abs(c).sum() <= MAX_AMPLITUDE + 1e-15
        d = perturbation_field(c, 0.022, 0.030, x, z)
        assert np.abs(d).max() <= np.abs(c).sum() + 1e-15
        assert np.array_equal(c, sample_perturbation(np.random.default_rng(seed)))
    assert not np.array_equal(sample_perturbation(np.random.default_rng(1)),
                              sample_perturbation(np.random.default_rng(2)))


def test_perturbation_moves_the_contact_surface_along_y_only():
    tip = sample_fingertip(np.random.default_rng(7), "ridged")
    plain = Fingertip(tip.family, tip.params, friction=tip.friction)
    a, b = tip.mesh.vertices, plain.mesh.vertices
    assert a.shape == b.shape
    assert np.array_equal(a[:, [0, 2]], b[:, [0, 2]])
    dy = b[:, 1] - a[:, 1]  # positive displacement = toward the object (-y)
    assert np.abs(dy).max() > 1e-5
    assert np.abs(dy).max() <= np.abs(tip.perturbation).sum() + 1e-12
    assert np.all(dy[np.isclose(b[:, 1], MOUNT_Y)] == 0)  # the mount face does not move


def test_sample_fingertip_is_deterministic():
    a = [sample_fingertip(np.random.default_rng(11)) for _ in range(2)]
    assert a[0] == a[1]
    assert np.array_equal(a[0].mesh.vertices, a[1].mesh.vertices)
    rng = np.random.default_rng(5)
    many = [sample_fingertip(rng) for _ in range(60)]
    assert len({t.family for t in many}) == len(FAMILY_NAMES)
    assert len(set(many)) == len(many)


@pytest.mark.parametrize("name", FAMILY_NAMES)
def test_sampled_parameters_respect_ranges(name):
    rng = np.random.default_rng(3)
    fam = FAMILIES[name]
    for _ in range(25):
        tip = sample_fingertip(rng, name)
        for spec, v in zip(fam.specs, tip.params, strict=True):
            assert spec.low <= v <= spec.high
            assert not spec.discrete or v in (0.0, 1.0)
        _, _, ys = surface_grid(tip, spacing=0.001)
        assert ys.max() <= MOUNT_Y - 0.001 and ys.min() >= -0.015


# --- bad input ----------------------------------------------------------------------------------


def test_unknown_family_names_the_known_ones():
    with pytest.raises(InputError, match="flat.*v_groove.*pins"):
        Fingertip("spiky", (0.02, 0.025))
    with pytest.raises(InputError, match="choose one of"):
        sample_fingertip(np.random.default_rng(0), "spiky")


@pytest.mark.parametrize(
    ("family", "params", "match"),
    [
        ("flat", (0.05, 0.025, 0.0), "width"),
        ("flat", (0.02, 0.025, -0.001), "chamfer"),
        ("flat", (0.02, 0.025), "takes 3 parameters"),
        ("v_groove", (0.02, 0.025, 0.5, 1.0, 0.003), "along_z"),
        ("v_groove", (0.018, 0.025, 1.0, np.deg2rad(150), 0.005), "groove mouth"),
        ("pins", (0.02, 0.025, 0.0, 0.003, 0.004, 0.004), "spacing"),
        ("dome", (0.02, 0.025, 0.01, float("nan")), "protrusion"),
    ],
)
def test_out_of_range_parameters(family, params, match):
    with pytest.raises(InputError, match=match):
        Fingertip(family, params)


def test_bad_perturbation_friction_and_grid():
    with pytest.raises(InputError, match="exceeds"):
        Fingertip("flat", (0.02, 0.025, 0.0), perturbation=(0.003,) + (0.0,) * (N_MODES - 1))
    with pytest.raises(InputError, match="coefficients"):
        Fingertip("flat", (0.02, 0.025, 0.0), perturbation=(0.0,))
    with pytest.raises(InputError, match="friction"):
        Fingertip("flat", (0.02, 0.025, 0.0), friction=3.0)
    with pytest.raises(InputError, match="grid"):
        default_fingertip("flat").voxels(17)


# --- poses --------------------------------------------------------------------------------------


def test_poses_are_unit_canonical_and_aim_at_the_part():
    rng = np.random.default_rng(0)
    p = sample_poses(rng, 2000, PoseDistribution(aim_sigma=0.0, standoff_min=0.01))
    assert p.shape == (2000, 7)
    q = p[:, 3:]
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0) and np.all(q[:, 0] >= 0)
    R = quat_to_matrix(q)
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3)) and np.allclose(np.linalg.det(R), 1.0)
    approach = R[:, :, 2]
    to_centre = -p[:, :3] / np.linalg.norm(p[:, :3], axis=1, keepdims=True)
    assert np.allclose(np.einsum("ij,ij->i", approach, to_centre), 1.0)
    assert approach[:, 2].max() <= np.cos(np.deg2rad(80)) + 1e-9  # never from below the sides
    assert approach[:, 2].min() < -0.99  # top-down approaches are included
    # roll is uniform: the fingers' closing axis is spread all round for top-down grasps
    assert np.abs(R[:, :, 1].mean(axis=0)).max() < 0.1


def test_poses_default_distribution_is_seeded_and_near_the_part():
    a = sample_poses(np.random.default_rng(4), 300)
    assert np.array_equal(a, sample_poses(np.random.default_rng(4), 300))
    assert np.linalg.norm(a[:, :3], axis=1).max() <= 0.06 + np.sqrt(3) * 0.02
    assert np.all(a[:, 2] >= -0.02 + 0.06 * np.cos(np.deg2rad(100)) - 1e-12)  # never far below the part


def test_approach_quaternion_top_down():
    q = approach_quaternion(np.array([0.0, 0.0, -1.0]), np.array(0.0))
    R = quat_to_matrix(q)
    assert np.allclose(R[:, 2], [0, 0, -1]) and q[0] >= 0


# --- dataset ------------------------------------------------------------------------------------


def test_chunks_do_not_depend_on_chunking():
    cfg = FingertipDataConfig(count=4, poses_per_design=2).to_json()
    whole = make_chunk(cfg, 0, 4, 9)
    parts = [make_chunk(cfg, 0, 1, 9), make_chunk(cfg, 1, 4, 9)]
    for k, v in whole.items():
        assert np.array_equal(v, np.concatenate([p[k] for p in parts]), equal_nan=True)


def test_dataset_round_trip(tmp_path):
    out = tmp_path / "tips.h5"
    cfg = FingertipDataConfig(count=5, grid=16, poses_per_design=3)
    generate_fingertips(out, cfg, seed=2, chunk_size=2, progress=False)
    with h5py.File(out, "r") as f:
        assert f.attrs["kind"] == "fingertips" and f.attrs["grid_n"] == 16
        assert f.attrs["extent"] == FINGERTIP_EXTENT
        assert f["designs/voxels"].shape == (5, 16, 16, 16) and f["designs/voxels"].dtype == np.uint8
        assert f["designs/params"].shape == (5, MAX_PARAMS)
        assert f["designs/perturbation"].shape == (5, N_MODES)
        assert f["designs/family"].dtype == np.int16
        assert np.array_equal(f["samples/design_index"][:], np.repeat(np.arange(5), 3))
        pose = f["samples/pose"][:]
        assert pose.shape == (15, 7) and np.all(pose[:, 3] >= 0)
        vox = f["designs/voxels"][:]
    for i in range(5):
        tip = load_fingertip(out, i)
        assert np.array_equal(tip.voxels(16).astype(np.uint8), vox[i])
    assert resolve_fingertip(f"{out}:4") == load_fingertip(out, 4)
    assert resolve_fingertip("pins") == default_fingertip("pins")
    with pytest.raises(InputError, match="outside"):
        load_fingertip(out, 5)
    with pytest.raises(InputError, match="overwrite"):
        generate_fingertips(out, cfg, seed=2, progress=False)


def test_cli_writes_the_dataset(tmp_path, capsys):
    from grammargrasp.commands.data_fingertips import register_fingertips

    parser = argparse.ArgumentParser()
    register_fingertips(parser.add_subparsers())
    out = tmp_path / "cli.h5"
    args = parser.parse_args(["fingertips", "--out", str(out), "--count", "3", "--poses-per-design", "2",
                              "--families", "flat", "pins", "--seed", "1", "--workers", "1"])
    assert args.func(args) == 0
    assert "3 designs" in capsys.readouterr().out
    with h5py.File(out, "r") as f:
        assert set(f["designs/family"][:]) <= {FAMILY_NAMES.index("flat"), FAMILY_NAMES.index("pins")}
        assert len(f["samples/pose"]) == 6
    bad = parser.parse_args(["fingertips", "--out", str(tmp_path / "x.h5"), "--families", "nope"])
    with pytest.raises(InputError, match="unknown fingertip family"):
        bad.func(bad)
    again = parser.parse_args(["fingertips", "--out", str(out), "--count", "3"])
    with pytest.raises(InputError, match="overwrite"):
        again.func(again)


def test_gallery_png(tmp_path):
    from grammargrasp.fingertips.gallery import draw_gallery

    path = draw_gallery(tmp_path / "g.png", [default_fingertip("v_groove")], dpi=40)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_console_entry(tmp_path):
    from conftest import run_cli

    out = tmp_path / "tips.h5"
    ok = run_cli("data", "fingertips", "--out", str(out), "--count", "2", "--workers", "1",
                 "--json", str(tmp_path / "s.json"))
    assert ok.returncode == 0, ok.stderr
    assert out.exists() and (tmp_path / "s.json").exists()
    bad = run_cli("data", "fingertips", "--out", str(tmp_path / "b.h5"), "--count", "2", "--families", "x")
    assert bad.returncode == 2 and "unknown fingertip family" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
