"""binvox files, user meshes with units, repair and refusal, appending to a dataset."""

import struct
from pathlib import Path

import numpy as np
import pytest
import trimesh

from grammargrasp.errors import InputError
from grammargrasp.io import load_mesh, read_binvox, read_target, write_binvox
from grammargrasp.targets import PHYS_MASS, TargetConfig, generate_targets
from grammargrasp.userparts import append_imported, import_mesh, write_imported
from grammargrasp.voxels import Mesh, voxelize_mesh


def test_binvox_round_trip(tmp_path, rng):
    vox = rng.random((16, 16, 16)) < 0.3
    vox[:, :, :3] = True  # long runs (> 255) exercise the run-length split
    write_binvox(tmp_path / "v.binvox", vox, (-0.06, -0.06, -0.06), 0.12)
    back, translate, scale = read_binvox(tmp_path / "v.binvox")
    assert np.array_equal(back, vox)
    assert np.allclose(translate, -0.06) and scale == pytest.approx(0.12)


def test_binvox_order_is_y_fastest_then_z_then_x(tmp_path):
    vox = np.zeros((4, 4, 4), bool)
    vox[0, 0, 1] = True  # x=0, y=0, z=1 -> flat index x*16 + z*4 + y = 4
    write_binvox(tmp_path / "v.binvox", vox)
    body = (tmp_path / "v.binvox").read_bytes().split(b"data\n", 1)[1]
    assert list(body[:4]) == [0, 4, 1, 1]


def test_binvox_garbage_is_refused(tmp_path):
    (tmp_path / "g.binvox").write_bytes(b"#binvox 1\ndim 4 4 4\ndata\n\x01")
    with pytest.raises(InputError, match="truncated"):
        read_binvox(tmp_path / "g.binvox")


def export_box(path, size_in_file_units):
    trimesh.creation.box(size_in_file_units).export(path)


@pytest.mark.parametrize("units,factor", [("cm", 0.01), ("mm", 0.001), ("m", 1.0)])
def test_units_are_converted_on_import(tmp_path, units, factor):
    size_m = np.array([0.05, 0.03, 0.02])
    export_box(tmp_path / "part.stl", size_m / factor)
    part = import_mesh(tmp_path / "part.stl", units)
    assert np.allclose(part.size, size_m)
    assert part.physical[PHYS_MASS] == pytest.approx(1240 * np.prod(size_m), rel=1e-6)  # STL stores float32
    assert part.voxels.sum() > 0


def test_a_mesh_with_holes_is_repaired_or_voxelized_by_winding_number_and_an_open_shell_refused(tmp_path, caplog):
    box = trimesh.creation.box((3, 3, 3))
    box.export(tmp_path / "box.stl")
    closed = import_mesh(tmp_path / "box.stl", "cm")
    top = box.face_normals[:, 2] > 0.5
    holed = trimesh.Trimesh(box.vertices, box.faces[~top])  # the top face missing: a flat hole, safely closable
    holed.export(tmp_path / "holed.stl")
    assert import_mesh(tmp_path / "holed.stl", "cm").physical[PHYS_MASS] == pytest.approx(1240 * 0.03**3, rel=1e-6)
    assert "filling its flat holes" in caplog.text
    # issue 11.7: holes that cannot be filled flat used to be refused ("not a closed solid")
    bent = np.abs(box.face_normals[:, 2]) < 0.5
    corner = np.flatnonzero(bent)[:1].tolist() + np.flatnonzero(top)[:1].tolist()  # a hole bent over an edge
    trimesh.Trimesh(box.vertices, np.delete(box.faces, corner, axis=0)).export(tmp_path / "bent.stl")
    part = import_mesh(tmp_path / "bent.stl", "cm")
    assert "bent.stl is not a closed solid (4 boundary edges): voxelized by generalized winding number" in caplog.text
    assert (part.voxels != closed.voxels).sum() <= 3  # nearly the closed box: only the cut corner differs
    assert part.physical[PHYS_MASS] == pytest.approx(closed.physical[PHYS_MASS], rel=0.06)
    sphere = trimesh.creation.icosphere(2, radius=2.0)
    keep = sphere.triangles_center[:, 2] < 1.0  # a sphere scanned without its top: a large, uneven rim
    trimesh.Trimesh(sphere.vertices, sphere.faces[keep]).export(tmp_path / "capless.stl")
    capless = import_mesh(tmp_path / "capless.stl", "cm")
    assert 0.8 < capless.physical[PHYS_MASS] / (1240 * sphere.volume * 1e-6) < 0.95  # the cap is about 16 % of it
    shell = sphere.triangles_center[:, 2] < 0.0  # a hemisphere shell: a bowl or half a ball? ambiguous
    trimesh.Trimesh(sphere.vertices, sphere.faces[shell]).export(tmp_path / "bowl.stl")
    with pytest.raises(InputError, match="not a closed solid .* ambiguous"):
        import_mesh(tmp_path / "bowl.stl", "cm")
    trimesh.Trimesh([[0, 0, 0], [3, 0, 0], [3, 3, 0], [0, 3, 0]], [[0, 1, 2], [0, 2, 3]]).export(tmp_path / "sheet.stl")
    with pytest.raises(InputError, match="not a closed solid .* no volume"):
        import_mesh(tmp_path / "sheet.stl", "cm")


def test_bad_mesh_files_get_one_line_errors(tmp_path):
    (tmp_path / "empty.stl").write_bytes(b"")
    (tmp_path / "garbage.stl").write_bytes(np.random.default_rng(0).bytes(3000))
    export_box(tmp_path / "good.stl", (3, 3, 3))
    data = (tmp_path / "good.stl").read_bytes()
    (tmp_path / "truncated.stl").write_bytes(data[: len(data) // 2 + 7])
    nan = bytearray(data)
    nan[84 + 12 : 84 + 16] = struct.pack("<f", float("nan"))  # first vertex x of the first facet
    (tmp_path / "nan.stl").write_bytes(bytes(nan))
    for name, pattern in [("empty", "empty"), ("garbage", "could not be read|no triangles|closed"),
                          ("truncated", "could not be read|truncated|no triangles|closed"),
                          ("nan", "NaN"), ("missing", "does not exist")]:
        with pytest.raises(InputError, match=pattern) as err:
            load_mesh(tmp_path / f"{name}.stl", "cm")
        assert "\n" not in str(err.value)
    with pytest.raises(InputError, match="unknown units"):
        load_mesh(tmp_path / "good.stl", "inch")


def test_a_part_larger_than_the_grid_says_both_sizes(tmp_path):
    export_box(tmp_path / "big.stl", (20, 3, 3))
    with pytest.raises(InputError, match=r"200\.0 x 30\.0 x 30\.0 mm, larger than the 120 mm"):
        import_mesh(tmp_path / "big.stl", "cm")


def test_guessed_units_warn(tmp_path, caplog):
    export_box(tmp_path / "mm.stl", (50, 30, 20))
    part = import_mesh(tmp_path / "mm.stl", None)
    assert np.allclose(part.size, [0.05, 0.03, 0.02])
    assert "guessing 'mm'" in caplog.text


@pytest.mark.parametrize("extent, units", [(40.0, "mm"), (110.0, "mm"), (4.0, "cm"), (0.05, "m"), (400.0, "mm"),
                                           (0.3, "m"), (30.0, "mm")])
def test_guessed_units_prefer_the_one_the_target_grid_holds(extent, units):
    """A 40-unit part is 40 mm (it fits the 120 mm grid), not 40 cm; a part no unit fits is guessed by size."""
    from grammargrasp.io import guess_units

    assert guess_units(extent) == units


def test_imported_part_appends_to_a_dataset_and_reads_back(tmp_path):
    ds = generate_targets(tmp_path / "t.h5", TargetConfig(parts=4, samples=6), seed=0, progress=False)
    export_box(tmp_path / "part.stl", (5, 3, 2))
    part = import_mesh(tmp_path / "part.stl", "cm")
    index = append_imported(ds, part)
    assert index == 6
    s = read_target(ds, index)
    assert s.label == -1 and np.array_equal(s.voxels, part.voxels.astype(bool))
    assert np.allclose(s.mesh.vertices, part.mesh.vertices)
    assert read_target(ds, 5).label >= 0  # the old samples are intact
    write_imported(tmp_path / "one.h5", part, 16, 0.12)
    assert np.allclose(read_target(tmp_path / "one.h5", 0).physical, part.physical)
    with pytest.raises(InputError, match="--grid 16"):
        append_imported(ds, import_mesh(tmp_path / "part.stl", "cm", grid=32))


def _concatenated(*meshes) -> trimesh.Trimesh:
    """Closed meshes written into one mesh as they are, as an export of several bodies does."""
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    return trimesh.Trimesh(np.concatenate([m.vertices for m in meshes]),
                           np.concatenate([m.faces + o for m, o in zip(meshes, offsets, strict=True)]), process=False)


def _box(lo, hi) -> trimesh.Trimesh:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return trimesh.creation.box(hi - lo, trimesh.transformations.translation_matrix((lo + hi) / 2))


def test_two_overlapping_bodies_in_one_closed_mesh_voxelize_to_their_union_and_weigh_its_volume(tmp_path, caplog):
    # issue 11.7: a closed, self-intersecting mesh took the closed-solid path: ray parity called the overlap
    # outside, and the volume counted it twice. Box faces fall on cells of the 16^3 grid and of the lattice.
    a = _box((-3.0, -1.5, -1.5), (1.5, 1.5, 1.5))  # cm
    b = _box((-1.5, -2.25, -0.75), (3.0, 2.25, 0.75))
    _concatenated(a, b).export(tmp_path / "two.stl")
    assert trimesh.load(tmp_path / "two.stl").is_watertight
    part = import_mesh(tmp_path / "two.stl", "cm")
    assert "two.stl is closed but intersects itself (winding number 2 where it overlaps itself): voxelized by " \
           "generalized winding number" in caplog.text
    union = 4.5 * 3 * 3 + 4.5 * 4.5 * 1.5 - 3 * 3 * 1.5  # cm^3
    assert part.physical[PHYS_MASS] == pytest.approx(1240 * union * 1e-6, rel=1e-5)
    assert np.allclose(part.shift, 0)  # the union's bounds are centred: the boxes' voxels are in the same grid
    a_vox, b_vox = (voxelize_mesh(Mesh(box.vertices * 0.01, box.faces), 0.12, 16) for box in (a, b))
    assert np.array_equal(part.voxels, a_vox | b_vox) and (a_vox & b_vox).any()


def test_a_simple_closed_mesh_and_a_cavity_keep_the_exact_closed_path(tmp_path, caplog):
    outer = _box((-3.0, -2.0, -1.0), (3.0, 2.0, 1.0))
    hollow = _concatenated(outer, _box((-1.0, -1.0, -0.5), (1.0, 1.0, 0.5)))
    hollow.faces[12:] = hollow.faces[12:, ::-1]  # the inner shell faces inward: a cavity, not an overlap
    hollow.export(tmp_path / "hollow.stl")
    part = import_mesh(tmp_path / "hollow.stl", "cm")
    assert part.physical[PHYS_MASS] == pytest.approx(1240 * (48 - 4) * 1e-6, rel=1e-6)  # exact, not voxels
    assert "winding" not in caplog.text


def test_a_closed_mesh_mostly_inside_out_is_refused_as_ambiguous(tmp_path):
    # a bow-tie prism: its outline crosses itself, so one lobe is a solid and the other the same inside out
    outline = np.array([[0.0, 0.0], [3.0, 1.0], [3.0, 0.0], [0.0, 2.0]])
    v = np.concatenate([np.c_[outline, np.zeros(4)], np.c_[outline, np.ones(4)]])
    sides = [f for i in range(4) for f in ([i, (i + 1) % 4, 4 + (i + 1) % 4], [i, 4 + (i + 1) % 4, 4 + i])]
    caps = [[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7]]
    bowtie = trimesh.Trimesh(v, sides + caps, process=False)
    assert bowtie.is_watertight and bowtie.volume != 0
    bowtie.export(tmp_path / "bowtie.stl")
    with pytest.raises(InputError, match=r"bowtie.stl is closed but intersects itself .* inside out.*ambiguous"):
        import_mesh(tmp_path / "bowtie.stl", "cm")


def test_the_readme_example_bracket_is_a_closed_part_that_fits_the_grid():
    part = import_mesh(Path(__file__).parents[1] / "examples" / "bracket.stl", "mm")
    np.testing.assert_allclose(part.size, [0.040, 0.030, 0.030], atol=1e-6)
    volume = 40 * 30 * 5 + 40 * 5 * 25 - 2 * 5 * trimesh.creation.cylinder(3.0, 1.0, sections=32).volume  # mm^3
    assert part.physical[PHYS_MASS] == pytest.approx(1240 * volume * 1e-9, rel=1e-5)
