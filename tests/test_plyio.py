"""The one PLY layer (rooftops.core.plyio): round trips, other writers' files, errors, the CLI on ASCII PLY."""

import json

import numpy as np
import pytest

from rooftops.cli import main
from rooftops.core.mesh import MeshError, read_mesh
from rooftops.core.plyio import PlyError, read_face_property, read_ply, write_labelled_ply, write_ply

#: UTM-size coordinates (metres): float32 would lose everything below 0.5 m
UTM = np.array([4.5e5, 5.0e6, 31.0])


def _quad_mesh():
    """Two triangles of a unit square far from the origin, with sub-millimetre detail."""
    v = UTM + np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
    v += np.array([1e-7, 2e-8, 3.3e-9])
    f = np.array([[0, 1, 2], [0, 2, 3]])
    return v, f


@pytest.mark.parametrize("ascii", [False, True])
def test_round_trip(tmp_path, ascii):
    v, f = _quad_mesh()
    path = tmp_path / "m.ply"
    write_ply(path, v, f, ascii=ascii,
              face_properties={"segment": np.array([7, -1]), "weight": np.array([0.25, 1e-12]),
                               "flag": np.array([True, False])},
              vertex_properties={"support": np.arange(4), "quality": np.array([0.5, 1.5, 2.5, 3.5], np.float32)},
              vertex_colours=np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255], [1, 2, 3]], np.uint8),
              face_colours=np.array([[10, 20, 30, 255], [40, 50, 60, 128]], np.uint8),
              normals=np.tile([0.0, 0.0, 1.0], (4, 1)))
    assert path.read_bytes().startswith(b"ply\nformat " + (b"ascii" if ascii else b"binary_little_endian"))
    ply = read_ply(path)
    assert ply.text == ascii
    assert ply.vertices.dtype == np.float64 and ply.faces.dtype == np.int64
    assert np.abs(ply.vertices - v).max() <= 1e-9
    assert np.array_equal(ply.faces, f) and ply.polygon is None
    fp = ply.face_properties
    assert set(fp) == {"segment", "weight", "flag"}
    assert fp["segment"].dtype == np.int32 and fp["segment"].tolist() == [7, -1]
    assert fp["weight"].dtype == np.float64 and fp["weight"].tolist() == [0.25, 1e-12]
    assert fp["flag"].tolist() == [1, 0]
    assert ply.vertex_properties["support"].tolist() == [0, 1, 2, 3]
    assert ply.vertex_properties["quality"].dtype == np.float32
    assert ply.vertex_colours.tolist() == [[255, 0, 0], [0, 255, 0], [0, 0, 255], [1, 2, 3]]
    assert ply.face_colours.tolist() == [[10, 20, 30, 255], [40, 50, 60, 128]]
    assert np.array_equal(ply.normals, np.tile([0.0, 0.0, 1.0], (4, 1)))
    assert np.array_equal(ply.face_label("segment"), [7, -1])
    # read_mesh goes through the same reader (float64, no trimesh float32)
    rv, rf = read_mesh(path)
    assert np.abs(rv - v).max() <= 1e-9 and np.array_equal(rf, f)


@pytest.mark.parametrize("ascii", [False, True])
def test_files_open_in_trimesh_and_open3d(tmp_path, ascii):
    import open3d as o3d
    import trimesh

    v, f = _quad_mesh()
    path = tmp_path / "m.ply"
    write_labelled_ply(path, v, f, {"roof_plane": np.array([0, 1])}, np.array([[1, 2, 3], [4, 5, 6]], np.uint8))
    if ascii:
        write_ply(path, v, f, face_properties={"roof_plane": np.array([0, 1])}, ascii=True)
    t = trimesh.load(path, process=False)
    assert np.abs(np.asarray(t.vertices) - v).max() <= 1e-9 and np.array_equal(t.faces, f)
    m = o3d.io.read_triangle_mesh(str(path))
    assert np.abs(np.asarray(m.vertices) - v).max() <= 1e-9 and np.array_equal(np.asarray(m.triangles), f)


def test_point_cloud(tmp_path):
    pts = UTM + np.random.default_rng(0).random((50, 3))
    write_ply(tmp_path / "c.ply", pts, normals=np.ones((50, 3), np.float32), vertex_properties={"support": np.full(50, 3)})
    text = (tmp_path / "c.ply").read_bytes()
    assert b"property float nx" in text and b"element face" not in text
    ply = read_ply(tmp_path / "c.ply", require_faces=False)
    assert np.array_equal(ply.vertices, pts) and ply.faces.shape == (0, 3)
    assert ply.vertex_properties["support"].tolist() == [3] * 50
    with pytest.raises(PlyError, match=r"c\.ply: no 'face' element"):
        read_ply(tmp_path / "c.ply")


HAND_WRITTEN = """ply
format ascii 1.0
comment two triangles typed by hand
element vertex 4
property float x
property float y
property float z
element face 2
property list uchar int vertex_indices
property int gt_plane
end_header
0 0 0
1 0 0
1 1 0.5
0 1 0.5
3 0 1 2 4
3 0 2 3 -1
"""


def test_hand_written_ascii(tmp_path):
    path = tmp_path / "hand.ply"
    path.write_text(HAND_WRITTEN)
    ply = read_ply(path)
    assert ply.text and ply.comments == ("two triangles typed by hand",)
    assert ply.vertices.tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 0.5], [0, 1, 0.5]]
    assert ply.faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    assert read_face_property(path, "gt_plane").tolist() == [4, -1]
    # Windows line ends and extra blank spaces
    path.write_bytes(HAND_WRITTEN.replace("\n", "  \r\n").encode())
    assert read_ply(path).faces.tolist() == [[0, 1, 2], [0, 2, 3]]


def test_polygons_are_fan_triangulated(tmp_path):
    text = HAND_WRITTEN.replace("element face 2", "element face 1").split("end_header\n")[0]
    text += "end_header\n0 0 0\n1 0 0\n1 1 0.5\n0 1 0.5\n4 0 1 2 3 9\n"
    (tmp_path / "quad.ply").write_text(text)
    ply = read_ply(tmp_path / "quad.ply")
    assert ply.faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    assert ply.polygon.tolist() == [0, 0] and ply.face_properties["gt_plane"].tolist() == [9, 9]
    # mixed triangles and polygons (plyfile's row-by-row reader), binary as well
    text = text.replace("element face 1", "element face 2") + "3 0 1 3 5\n"
    (tmp_path / "mixed.ply").write_text(text)
    ply = read_ply(tmp_path / "mixed.ply")
    assert ply.faces.tolist() == [[0, 1, 2], [0, 2, 3], [0, 1, 3]]
    assert ply.polygon.tolist() == [0, 0, 1] and ply.face_label("gt_plane").tolist() == [9, 9, 5]
    import plyfile

    data = plyfile.PlyData.read(str(tmp_path / "mixed.ply"))
    data.text = False
    data.write(str(tmp_path / "mixed_bin.ply"))
    binary = read_ply(tmp_path / "mixed_bin.ply")
    assert not binary.text and binary.faces.tolist() == ply.faces.tolist()


def test_big_endian_and_other_writers(tmp_path):
    import open3d as o3d
    import trimesh

    v, f = _quad_mesh()
    # big-endian binary, by hand (plyfile 1.1.5 writes scalars native-endian next to list properties)
    vr = np.empty(4, [("x", ">f8"), ("y", ">f8"), ("z", ">f8")])
    vr["x"], vr["y"], vr["z"] = v.T
    fr = np.empty(2, [("n", "u1"), ("vertex_indices", ">i4", (3,)), ("building", ">i2")])
    fr["n"], fr["vertex_indices"], fr["building"] = 3, f, [3, -1]
    header = ("ply\nformat binary_big_endian 1.0\nelement vertex 4\nproperty double x\nproperty double y\n"
              "property double z\nelement face 2\nproperty list uchar int vertex_indices\nproperty short building\nend_header\n")
    (tmp_path / "big.ply").write_bytes(header.encode() + vr.tobytes() + fr.tobytes())
    ply = read_ply(tmp_path / "big.ply")
    assert np.array_equal(ply.vertices, v) and np.array_equal(ply.faces, f)
    assert ply.face_label("building").tolist() == [3, -1]
    # ASCII written by trimesh and by Open3D
    small = v - UTM
    trimesh.Trimesh(small, f, process=False).export(tmp_path / "tm.ply", encoding="ascii")
    assert b"format ascii" in (tmp_path / "tm.ply").read_bytes()[:40]
    assert np.allclose(read_ply(tmp_path / "tm.ply").vertices, small, atol=1e-6)
    assert np.array_equal(read_ply(tmp_path / "tm.ply").faces, f)
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(small), o3d.utility.Vector3iVector(f))
    m.compute_vertex_normals()
    o3d.io.write_triangle_mesh(str(tmp_path / "o3d.ply"), m, write_ascii=True)
    ply = read_ply(tmp_path / "o3d.ply")
    assert ply.text and np.allclose(ply.vertices, small, atol=1e-6) and np.array_equal(ply.faces, f)
    assert np.allclose(ply.normals, [0, 0, 1])


def test_errors_name_the_file(tmp_path):
    v, f = _quad_mesh()

    def fails(path, text):
        with pytest.raises(PlyError, match=text) as info:
            read_ply(path)
        assert isinstance(info.value, MeshError) and str(path) in str(info.value)
        with pytest.raises(MeshError, match=text):
            read_mesh(path)

    fails(tmp_path / "missing.ply", "no such file")
    (tmp_path / "empty.ply").write_bytes(b"")
    fails(tmp_path / "empty.ply", "empty")
    (tmp_path / "text.ply").write_text("hello\n")
    fails(tmp_path / "text.ply", "not a PLY file")
    # truncated binary
    write_ply(tmp_path / "t.ply", v, f)
    data = (tmp_path / "t.ply").read_bytes()
    (tmp_path / "t.ply").write_bytes(data[:-5])
    fails(tmp_path / "t.ply", "truncated: the header declares 2 faces, the file ends after 1")
    (tmp_path / "t.ply").write_bytes(data[: data.index(b"end_header")])
    fails(tmp_path / "t.ply", "not a valid PLY file: bad header")
    # ASCII with a bad line, and with lines missing
    (tmp_path / "bad.ply").write_text(HAND_WRITTEN.replace("1 1 0.5", "1 one 0.5"))
    fails(tmp_path / "bad.ply", "malformed input in element 'vertex', row 2")
    (tmp_path / "short.ply").write_text(HAND_WRITTEN.rsplit("3 0 2 3", 1)[0])
    fails(tmp_path / "short.ply", "truncated: the header declares 2 faces, the file ends after 1")
    # face index out of range, binary and ASCII
    write_ply(tmp_path / "range.ply", v, f)
    data = bytearray((tmp_path / "range.ply").read_bytes())
    data[-4:] = np.array([99], "<i4").tobytes()  # the last corner of the last face
    (tmp_path / "range.ply").write_bytes(bytes(data))
    fails(tmp_path / "range.ply", r"index vertices outside 0\.\.3 \(first: face 1")
    (tmp_path / "range_a.ply").write_text(HAND_WRITTEN.replace("3 0 2 3 -1", "3 0 2 4 -1"))
    fails(tmp_path / "range_a.ply", "outside 0..3")
    # NaN coordinates
    (tmp_path / "nan.ply").write_text(HAND_WRITTEN.replace("1 0 0", "nan 0 0"))
    fails(tmp_path / "nan.ply", "NaN or infinite coordinates")
    # no faces / no vertex element
    write_ply(tmp_path / "nofaces.ply", v, np.zeros((0, 3), int))
    fails(tmp_path / "nofaces.ply", "no faces")
    (tmp_path / "novertex.ply").write_text("ply\nformat ascii 1.0\nelement point 1\nproperty float x\nend_header\n1\n")
    fails(tmp_path / "novertex.ply", "no 'vertex' element")


def test_labels_are_checked(tmp_path):
    v, f = _quad_mesh()
    write_ply(tmp_path / "f.ply", v, f, face_properties={"whole": np.array([1.0, 2.0]), "half": np.array([1.0, 2.5])})
    ply = read_ply(tmp_path / "f.ply")
    assert ply.face_label("whole").tolist() == [1, 2]  # integral floats are fine
    with pytest.raises(PlyError, match=r"f\.ply: face property 'half': 1 non-integer value\(s\) \(face 1: 2\.5\)"):
        ply.face_label("half")
    with pytest.raises(PlyError, match=r"no face property 'nope' \(has: whole, half\)"):
        read_face_property(tmp_path / "f.ply", "nope")


def test_write_errors(tmp_path):
    v, f = _quad_mesh()
    with pytest.raises(PlyError, match="outside"):
        write_ply(tmp_path / "x.ply", v, f + 4)
    with pytest.raises(PlyError, match="does not fit"):
        write_ply(tmp_path / "x.ply", v, f, face_properties={"big": np.array([0, 2**40])})
    with pytest.raises(PlyError, match=r"must be \(2,\)"):
        write_ply(tmp_path / "x.ply", v, f, face_properties={"short": np.array([1])})
    assert not (tmp_path / "x.ply").exists()


# --- the CLI on ASCII PLY ------------------------------------------------------------------------


def _ascii_copy(src, dst):
    ply = read_ply(src)
    write_ply(dst, ply.vertices, ply.faces, face_properties=ply.face_properties, ascii=True)
    return dst


def test_tiles_on_ascii_ply(tmp_path):
    from rooftops.synth.buildings import building_mesh
    from rooftops.tiles.split import SOURCE_FACE

    b = building_mesh("gable", target_faces=6000, seed=2)
    write_ply(tmp_path / "house.ply", b.vertices + UTM, b.faces, face_properties={"gt_plane": b.plane}, ascii=True)
    assert main(["tiles", str(tmp_path / "house.ply"), "-o", str(tmp_path / "tiles"), "--set", "render=false", "--quiet"]) == 0
    index = json.loads((tmp_path / "tiles" / "tiles.json").read_text())
    assert [t["file"] for t in index["tiles"]] == ["b000.ply"]
    assert index["face_properties"] == [SOURCE_FACE, "gt_plane"]
    tile = read_ply(tmp_path / "tiles" / "b000.ply")
    src = tile.face_label(SOURCE_FACE)
    assert np.array_equal(tile.face_label("gt_plane"), b.plane[src])
    assert np.abs(tile.vertices[tile.faces] - (b.vertices + UTM)[b.faces[src]]).max() <= 1e-9


@pytest.fixture(scope="module")
def segmented(tmp_path_factory):
    """A hip roof segmented from an ASCII PLY, and its labels in an ASCII PLY."""
    from rooftops.synth.buildings import building_mesh

    d = tmp_path_factory.mktemp("ascii")
    b = building_mesh("hip", target_faces=8000, seed=4)
    write_ply(d / "hip.ply", b.vertices, b.faces, ascii=True)
    write_ply(d / "labels.ply", b.vertices, b.faces, face_properties={"gt_plane": b.plane}, ascii=True)
    assert main(["segment", str(d / "hip.ply"), "-o", str(d / "out"), "--quiet", "--set", "render.enabled=false"]) == 0
    return d, b


def test_evaluate_labels_from_ascii_ply(segmented, tmp_path):
    d, b = segmented
    out = tmp_path / "ev"
    assert main(["evaluate", str(d / "out"), "--labels", str(d / "labels.ply"), "-o", str(out), "--quiet"]) == 0
    s = json.loads((out / "evaluation.json").read_text())["scores"]
    assert s["n_truth"] == s["n_pred"] == 4 and s["completeness"] == 1.0
    # an ASCII copy of the OUTDIR's own segments.ply reads the same
    _ascii_copy(d / "out" / "segments.ply", tmp_path / "segments_ascii.ply")
    assert np.array_equal(read_face_property(tmp_path / "segments_ascii.ply", "roof_plane"),
                          read_face_property(d / "out" / "segments.ply", "roof_plane"))


def test_evaluate_refuses_fractional_labels(segmented, tmp_path, capsys):
    d, b = segmented
    write_ply(tmp_path / "frac.ply", b.vertices, b.faces, face_properties={"gt_plane": b.plane + 0.5}, ascii=True)
    assert main(["evaluate", str(d / "out"), "--labels", str(tmp_path / "frac.ply"), "-o", str(tmp_path / "ev"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "frac.ply: face property 'gt_plane'" in err and "non-integer" in err
