"""The inside test for open and self-intersecting meshes (issue 11.7): winding numbers, the fast sum, the
self-intersection check of closed meshes, the solid they enclose."""

import numpy as np
import pytest
import trimesh

from grammargrasp.errors import InputError
from grammargrasp.targets import CLASS_NAMES, TargetConfig, class_id, sample_part
from grammargrasp.voxels import Mesh, mass_properties, voxelize_mesh
from grammargrasp.winding import closed_winding_range, voxel_surface, winding_numbers, winding_solid


def box_mesh(size) -> Mesh:
    m = trimesh.creation.box(size)
    return Mesh(np.asarray(m.vertices, float), np.asarray(m.faces, np.int64))


def test_winding_numbers_are_one_inside_zero_outside_and_count_overlaps_and_orientation():
    box = box_mesh((0.04, 0.03, 0.02))
    pts = np.array([[0.0, 0.0, 0.0], [0.019, 0.014, -0.009], [0.03, 0.0, 0.0], [0.0, 0.0, 0.5]])
    np.testing.assert_allclose(winding_numbers(box, pts), [1, 1, 0, 0], atol=1e-12)
    flipped = Mesh(box.vertices, box.faces[:, ::-1])
    np.testing.assert_allclose(winding_numbers(flipped, pts), [-1, -1, 0, 0], atol=1e-12)
    moved = box.transformed(trimesh.transformations.translation_matrix([0.01, 0.0, 0.0]))
    two = Mesh(np.concatenate([box.vertices, moved.vertices]), np.concatenate([box.faces, moved.faces + 8]))
    np.testing.assert_allclose(winding_numbers(two, [[0.015, 0, 0], [-0.015, 0, 0]]), [2, 1], atol=1e-12)


def test_the_fast_winding_number_of_a_large_mesh_is_within_a_hundredth_of_the_exact_sum():
    s = trimesh.creation.icosphere(3, radius=0.04)
    keep = s.triangles_center[:, 2] < 0.02  # open: its winding number takes every value in (0, 1)
    mesh = Mesh(np.asarray(s.vertices), np.asarray(s.faces[keep], np.int64))
    pts = np.random.default_rng(3).uniform(-0.045, 0.045, (1500, 3))
    exact = winding_numbers(mesh, pts, far=np.inf)
    assert 0.2 < (exact > 0.5).mean() < 0.6 and (np.abs(exact - 0.5) < 0.4).mean() > 0.1
    np.testing.assert_allclose(winding_numbers(mesh, pts), exact, atol=0.01)


def test_voxel_surface_is_a_closed_mesh_of_exactly_the_cells():
    occ = np.random.default_rng(4).random((16, 16, 16)) < 0.3
    occ[[0, -1]] = occ[:, [0, -1]] = occ[:, :, [0, -1]] = False
    h = 0.12 / 16
    mesh = voxel_surface(occ, np.full(3, -0.06), h)
    assert np.array_equal(voxelize_mesh(mesh, 0.12, 16), occ)
    assert mass_properties(mesh, 1.0).volume == pytest.approx(occ.sum() * h**3, rel=1e-9)  # outward faces


def _open_box(size):
    box = trimesh.creation.box(size)
    top = box.face_normals[:, 2] > 0.5
    return Mesh(np.asarray(box.vertices, float), np.asarray(box.faces[~top], np.int64))


@pytest.mark.parametrize("size", [(0.03, 0.03, 0.03), (0.05, 0.04, 0.03)])
def test_a_box_minus_one_face_voxelizes_like_the_closed_box(size):
    solid, median = winding_solid(_open_box(size))
    assert median > 0.8
    assert np.array_equal(voxelize_mesh(solid, 0.12, 16), voxelize_mesh(box_mesh(size), 0.12, 16))
    closed = mass_properties(box_mesh(size), 1240.0)
    mp = mass_properties(solid, 1240.0)
    assert mp.mass == pytest.approx(closed.mass, rel=1e-9)
    np.testing.assert_allclose(mp.principal_moments, closed.principal_moments, rtol=1e-6)


def test_a_sheet_and_an_open_shell_have_no_unambiguous_inside():
    sheet = Mesh(np.array([[0, 0, 0], [0.03, 0, 0], [0.03, 0.03, 0], [0, 0.03, 0.0]]), np.array([[0, 1, 2], [0, 2, 3]]))
    with pytest.raises(InputError, match="encloses no volume"):
        winding_solid(sheet)
    s = trimesh.creation.icosphere(2, radius=0.03)
    hemisphere = Mesh(np.asarray(s.vertices), np.asarray(s.faces[s.triangles_center[:, 2] < 0], np.int64))
    with pytest.raises(InputError, match="ambiguous"):
        winding_solid(hemisphere)
    with pytest.raises(InputError, match="ambiguous"):  # a shallow tray: a slab missing its top, or a tray?
        winding_solid(_open_box((0.05, 0.05, 0.015)))


def _joined(*meshes: Mesh) -> Mesh:
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    return Mesh(np.concatenate([m.vertices for m in meshes]),
                np.concatenate([m.faces + o for m, o in zip(meshes, offsets, strict=True)]))


def _moved(mesh: Mesh, shift) -> Mesh:
    return mesh.transformed(trimesh.transformations.translation_matrix(shift))


def test_closed_winding_range_finds_overlaps_however_they_touch_and_leaves_simple_solids_and_cavities():
    box = box_mesh((0.04, 0.03, 0.02))
    inner = box_mesh((0.01, 0.01, 0.01))
    cavity = Mesh(inner.vertices, inner.faces[:, ::-1])
    assert closed_winding_range(box) == (0, 1)
    assert closed_winding_range(_joined(box, cavity)) == (0, 1)
    assert closed_winding_range(_joined(box, _moved(box, [0, 0, 0.02]))) == (0, 1)  # stacked, face to face
    assert closed_winding_range(_joined(box, _moved(box, [0.01, 0, 0]))) == (0, 2)  # coplanar faces: no crossing
    assert closed_winding_range(_joined(box, inner)) == (0, 2)  # nested, both outward
    assert closed_winding_range(_joined(box, box)) == (0, 2)  # the same body twice
    thin = box_mesh((0.01, 0.01, 0.0005))  # 0.5 mm deep into the box's top: thinner than a lattice cell
    assert closed_winding_range(_joined(box, _moved(thin, [0, 0, 0.01]))) == (0, 2)
    inside_out = Mesh(box.vertices, box.faces[:, ::-1])
    assert closed_winding_range(_joined(_moved(box_mesh((0.08, 0.08, 0.08)), [0.05, 0, 0]), inside_out)) == (-1, 1)


def test_every_featurenet_class_and_rotated_solids_are_simple_closed_solids_to_the_check():
    config = TargetConfig(parts=24, samples=24)
    rng = np.random.default_rng(11)
    for name in CLASS_NAMES:  # CAD geometry: rays through edges and vertices of axis-aligned faces
        assert closed_winding_range(sample_part(rng, class_id(name), config).mesh()) == (0, 1), name
    for shape in (trimesh.creation.icosphere(3, radius=0.03), trimesh.creation.annulus(0.01, 0.03, 0.02),
                  trimesh.creation.cylinder(0.02, 0.05, sections=64), trimesh.creation.box((0.05, 0.03, 0.01))):
        shape.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
        assert closed_winding_range(Mesh(np.asarray(shape.vertices), np.asarray(shape.faces, np.int64))) == (0, 1)
