"""The voxel geometry core: exact voxelization, the box merge property, mass properties."""

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from grammargrasp.voxels import (
    Mesh,
    boxes_to_metric,
    cell_centres,
    mass_properties,
    merge_boxes,
    paint_boxes,
    voxelize_mesh,
)


def box_mesh(size, transform=None) -> Mesh:
    m = trimesh.creation.box(size, transform=transform)
    return Mesh(np.asarray(m.vertices, float), np.asarray(m.faces, np.int64))


def test_cell_centres_follow_the_design_convention():
    c = cell_centres(0.12, 16)
    assert c.shape == (16, 16, 16, 3)
    assert np.allclose(c[0, 0, 0], [-0.06 + 0.00375] * 3)
    assert np.allclose(c[15, 2, 7], [-0.06 + 15.5 * 0.0075, -0.06 + 2.5 * 0.0075, -0.06 + 7.5 * 0.0075])


def test_voxelize_box_marks_exactly_the_cells_whose_centres_are_inside():
    mesh = box_mesh((0.05, 0.03, 0.02), transform=trimesh.transformations.translation_matrix([0.004, -0.01, 0.0]))
    vox = voxelize_mesh(mesh, 0.12, 16)
    c = cell_centres(0.12, 16)
    expected = (np.abs(c[..., 0] - 0.004) < 0.025) & (np.abs(c[..., 1] + 0.01) < 0.015) & (np.abs(c[..., 2]) < 0.01)
    assert vox.sum() > 0
    assert np.array_equal(vox, expected)


def test_voxelize_sphere_volume_converges():
    s = trimesh.creation.icosphere(subdivisions=4, radius=0.04)
    mesh = Mesh(np.asarray(s.vertices), np.asarray(s.faces, np.int64))
    vox = voxelize_mesh(mesh, 0.12, 64)
    assert vox.sum() * (0.12 / 64) ** 3 == pytest.approx(s.volume, rel=0.01)
    # a rotated point test: every occupied centre is inside the sphere's polyhedron (radius <= 0.04)
    r = np.linalg.norm(cell_centres(0.12, 64)[vox], axis=1)
    assert r.max() <= 0.04


@settings(max_examples=60, deadline=None)
@given(arrays(np.bool_, st.tuples(st.integers(1, 9), st.integers(1, 9), st.integers(1, 9))))
def test_merge_boxes_covers_occupied_cells_exactly_once(grid):
    boxes = merge_boxes(grid)
    assert np.array_equal(paint_boxes(boxes, grid.shape), grid.astype(np.int64))
    assert np.all(boxes[:, 3:] > boxes[:, :3])
    assert np.all(boxes[:, 3:] <= np.array(grid.shape))


def test_merge_boxes_merges_a_solid_block_into_one_box():
    grid = np.zeros((16, 16, 16), bool)
    grid[2:9, 3:7, 4:15] = True
    boxes = merge_boxes(grid)
    assert boxes.tolist() == [[2, 3, 4, 9, 7, 15]]
    centre, half = boxes_to_metric(boxes, 0.16, 16)
    assert np.allclose(half[0], [0.035, 0.02, 0.055])
    assert np.allclose(centre[0], [-0.08 + 0.055, -0.08 + 0.05, -0.08 + 0.095])


def test_merge_boxes_is_much_smaller_than_one_box_per_voxel():
    s = trimesh.creation.icosphere(subdivisions=3, radius=0.04)
    vox = voxelize_mesh(Mesh(np.asarray(s.vertices), np.asarray(s.faces, np.int64)), 0.12, 32)
    assert len(merge_boxes(vox)) < vox.sum() / 10


def test_mass_properties_of_a_cube_match_the_analytic_values():
    a, rho = 0.05, 1240.0
    shift = np.array([0.01, -0.02, 0.005])
    mesh = box_mesh((a, a, a), transform=trimesh.transformations.translation_matrix(shift))
    mp = mass_properties(mesh, rho)
    m = rho * a**3
    assert mp.mass == pytest.approx(m, rel=1e-12)
    assert np.allclose(mp.com, shift, atol=1e-15)
    assert np.allclose(mp.inertia, np.eye(3) * m * a**2 / 6, rtol=1e-10, atol=1e-16)
    assert np.allclose(mp.principal_moments, [m * a**2 / 6] * 3, rtol=1e-10)


def test_mass_properties_of_a_rotated_box_sort_moments_and_give_axes():
    a, b, c, rho = 0.06, 0.04, 0.02, 1000.0
    rot = trimesh.transformations.rotation_matrix(0.7, [1, 2, 3])
    mp = mass_properties(box_mesh((a, b, c), transform=rot), rho)
    m = rho * a * b * c
    expected = sorted([m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12])
    assert np.allclose(mp.principal_moments, expected, rtol=1e-10)
    # the axis of the smallest moment is the box's long side (its x axis rotated)
    assert abs(abs(mp.principal_axes[:, 0] @ rot[:3, 0]) - 1) < 1e-9
    assert np.linalg.det(mp.principal_axes) == pytest.approx(1.0)
