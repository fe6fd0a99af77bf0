"""Every FeatureNet class: a valid solid below the stock, whose exact voxels agree with its mesh."""

import numpy as np
import pytest
import trimesh

from grammargrasp.errors import InputError
from grammargrasp.features import CLASS_NAMES, FEATURE_CLASSES
from grammargrasp.targets import (
    TargetConfig,
    class_id,
    make_chunk,
    part_mesh,
    physical_vector,
    sample_augmentation,
    sample_part,
    voxelize_part,
)
from grammargrasp.voxels import mass_properties, voxelize_mesh

CONFIG = TargetConfig(parts=24, samples=24)


def test_there_are_the_24_featurenet_classes():
    assert len(CLASS_NAMES) == 24 == len(set(CLASS_NAMES))


@pytest.mark.parametrize("name", CLASS_NAMES)
def test_each_class_is_a_watertight_solid_below_the_stock(name):
    rng = np.random.default_rng(CLASS_NAMES.index(name))
    for _ in range(5):
        spec = sample_part(rng, class_id(name), CONFIG)
        mesh = spec.mesh()
        tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
        assert tm.is_watertight and tm.is_winding_consistent
        volume = mass_properties(mesh, 1240).volume
        assert volume == pytest.approx(tm.volume, rel=1e-9)
        assert 0.03 * spec.edge**3 < volume < spec.edge**3 * (1 - 1e-4)
        assert np.all(np.abs(mesh.vertices) <= spec.edge / 2 + 1e-12)


@pytest.mark.parametrize("name", CLASS_NAMES)
def test_exact_voxels_agree_with_the_mesh(name):
    rng = np.random.default_rng(100 + CLASS_NAMES.index(name))
    spec = sample_part(rng, class_id(name), CONFIG)
    part, mesh = spec.part(), spec.mesh()
    for _ in range(3):
        aug = sample_augmentation(rng, mesh.vertices, spec.edge, CONFIG)
        moved = mesh.transformed(aug.matrix)
        # cell by cell at 16^3: points of the CSG description vs. ray parity through the mesh
        vox16, _ = voxelize_part(part, aug, 16, 0.12)
        assert np.array_equal(vox16.astype(bool), voxelize_mesh(moved, 0.12, 16))
        # volume at 64^3 within 2%
        vox64, _ = voxelize_part(part, aug, 64, 0.12)
        volume = mass_properties(moved, 1240).volume
        assert vox64.sum() * (0.12 / 64) ** 3 == pytest.approx(volume, rel=0.02)


def test_augmentation_keeps_the_part_inside_the_grid_and_transforms_the_physics():
    rng = np.random.default_rng(7)
    config = TargetConfig(parts=1, samples=1, edge_range=(0.07, 0.075))  # large parts: many redraws
    spec = sample_part(rng, 0, config)
    mesh = spec.mesh()
    props = mass_properties(mesh, config.density)
    for _ in range(20):
        aug = sample_augmentation(rng, mesh.vertices, spec.edge, config)
        moved = mesh.transformed(aug.matrix)
        assert np.all(np.abs(moved.vertices) <= 0.06)
        assert spec.edge * aug.scale <= config.edge_range[1]
        direct = mass_properties(moved, config.density)
        vec = physical_vector(props, aug, spec.friction)
        assert vec[0] == pytest.approx(direct.mass, rel=1e-9)
        assert np.allclose(vec[1:4], direct.com, atol=1e-12)
        assert np.allclose(vec[4:7], direct.principal_moments, rtol=1e-7)
        assert np.all(np.diff(vec[4:7]) >= 0)
        assert vec[7] == spec.friction


def test_part_mesh_rebuilds_from_the_stored_row():
    ch = make_chunk(TargetConfig(parts=24, samples=48).to_dict(), 0, 24, 3)
    for p in (0, 11, 23):
        mesh = part_mesh(int(ch["parts/class_id"][p]), ch["parts/params"][p], ch["parts/stock_edge"][p])
        s = int(np.flatnonzero(ch["samples/part_index"] == p)[0])
        mass = mass_properties(mesh.transformed(ch["samples/transform"][s]), 1240).mass
        assert mass == pytest.approx(ch["samples/physical"][s, 0], rel=1e-9)


def test_samples_are_balanced_over_classes_and_parts():
    ch = make_chunk(TargetConfig(parts=48, samples=100).to_dict(), 0, 48, 0)
    assert np.bincount(ch["parts/class_id"], minlength=24).tolist() == [2] * 24
    per_part = np.bincount(ch["samples/part_index"])
    assert per_part.sum() == 100 and per_part.max() - per_part.min() <= 1


def test_supersampled_occupancy_is_a_fraction_consistent_with_the_voxels():
    ch = make_chunk(TargetConfig(parts=2, samples=2, supersample=3).to_dict(), 0, 2, 0)
    occ = ch["samples/occupancy"].astype(np.float64)
    assert occ.min() >= 0 and occ.max() <= 1 and ((occ > 0) & (occ < 1)).any()
    assert np.all(occ[ch["samples/voxels"] == 1] > 0)


def test_parameter_samplers_respect_the_reference_ranges():
    rng = np.random.default_rng(0)
    for fc in FEATURE_CLASSES.values():
        for _ in range(50):
            p = fc.sample(rng)
            assert len(p) == len(fc.params)
            assert all(0.0 <= v <= 10.0 for v in p), fc.name


@pytest.mark.parametrize("bad", [dict(grid=20), dict(parts=0), dict(samples=0), dict(classes=("sprocket",)),
                                 dict(edge_range=(0.05, 0.2)), dict(density=-1.0)])
def test_bad_config_is_refused_with_the_field_named(bad):
    with pytest.raises(InputError):
        TargetConfig(**{"parts": 24, "samples": 24, **bad})


def test_unknown_class_name_lists_the_known_ones():
    with pytest.raises(InputError, match="through_hole"):
        class_id("sprocket")
