"""The voxel pictures draw each solid's outer faces, once, on the right planes."""

from __future__ import annotations

import numpy as np

from grammargrasp.plots import voxel_faces


def test_a_cube_has_six_faces_and_two_touching_cubes_ten():
    edges = (np.arange(4.0),) * 3
    one = np.zeros((3, 3, 3), dtype=bool)
    one[1, 1, 1] = True
    quads, normals = voxel_faces(one, edges)
    assert quads.shape == (6, 4, 3) and sorted(map(tuple, normals)) == sorted(
        [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)])
    for q, n in zip(quads, normals, strict=True):  # each face lies on the cube's plane along its normal
        axis = int(np.argmax(np.abs(n)))
        assert np.all(q[:, axis] == (2.0 if n[axis] > 0 else 1.0))
        assert np.allclose(np.sort(q[:, [d for d in range(3) if d != axis]], axis=0)[[0, -1]], [[1, 1], [2, 2]])
    two = one.copy()
    two[2, 1, 1] = True  # touches the border: its +x face is still drawn
    assert len(voxel_faces(two, edges)[0]) == 10


def test_a_full_grid_costs_its_surface_not_its_volume_and_an_empty_one_nothing():
    n = 16
    edges = (np.linspace(-8.0, 8.0, n + 1),) * 3
    quads, _ = voxel_faces(np.ones((n, n, n), dtype=bool), edges)
    assert len(quads) == 6 * n * n and quads.min() == -8.0 and quads.max() == 8.0
    assert voxel_faces(np.zeros((n, n, n), dtype=bool), edges)[0].shape == (0, 4, 3)
