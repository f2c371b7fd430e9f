"""Property-based fuzzing of what bad input reaches first (issue 16): the mesh intake of the
segmentation and the reading of label properties.

Random small meshes with NaN and infinite coordinates, repeated, degenerate, duplicate and
out-of-range faces, and random label property types go through the code a command runs;
each must either give a result that is consistent with its input or raise the package's own
error (:class:`~rooftops.core.mesh.MeshError`, :class:`~rooftops.core.plyio.PlyError`), never
another exception.  Example counts are small (the suite runs on 2 cores); ``derandomize``
keeps every run the same.
"""

from __future__ import annotations

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from rooftops.core.mesh import MeshError  # noqa: E402
from rooftops.core.plyio import PlyError, read_ply, write_ply  # noqa: E402
from rooftops.segment.s1_intake import intake  # noqa: E402

FUZZ = settings(max_examples=60, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

coordinate = st.one_of(
    st.floats(-100, 100, allow_nan=False),
    st.sampled_from([0.0, 1.0, 1e-12, np.nan, np.inf, -np.inf]),
)


@st.composite
def meshes(draw):
    """(vertices (n, 3), faces (m, 3)): a few vertices, faces that may repeat a vertex, repeat a
    face, or point past the vertices."""
    n = draw(st.integers(0, 12))
    vertices = np.array(draw(st.lists(st.tuples(coordinate, coordinate, coordinate), min_size=n, max_size=n)),
                        dtype=np.float64).reshape(-1, 3)
    m = draw(st.integers(0, 16))
    index = st.integers(-2, n + 1) if draw(st.booleans()) else st.integers(0, max(n - 1, 0))
    faces = np.array(draw(st.lists(st.tuples(index, index, index), min_size=m, max_size=m)), dtype=np.int64).reshape(-1, 3)
    if len(faces) and draw(st.booleans()):
        faces = np.concatenate([faces, faces[: draw(st.integers(1, len(faces)))]])  # duplicates
    return vertices, faces


@FUZZ
@given(meshes(), st.sampled_from(["z", "y"]))
def test_intake_repairs_or_refuses_with_its_own_error(mesh, up):
    vertices, faces = mesh
    try:
        taken = intake(vertices, faces, up=up, name="fuzz.ply")
    except MeshError as exc:
        assert str(exc).startswith("fuzz.ply: "), exc
        return
    m = taken.mesh
    # what is kept is a valid mesh that still maps every input face to a kept one
    assert len(m.faces) >= 1 and np.isfinite(m.vertices).all()
    assert m.faces.min() >= 0 and m.faces.max() < len(m.vertices)
    assert (m.face_areas > 0).all()
    assert len(taken.input_to_kept) == len(faces)
    assert taken.input_to_kept.min() >= 0 and taken.input_to_kept.max() < len(m.faces)
    assert len(np.unique(np.sort(m.faces, axis=1), axis=0)) == len(m.faces)  # no duplicate faces left


label_values = st.one_of(
    st.lists(st.integers(-3, 2**31 - 1), min_size=4, max_size=4).map(lambda v: np.array(v, dtype=np.int64)),
    st.lists(st.integers(0, 255), min_size=4, max_size=4).map(lambda v: np.array(v, dtype=np.uint8)),
    st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=4, max_size=4).map(
        lambda v: np.array(v, dtype=np.float32)),
    st.lists(st.floats(-1e17, 1e17), min_size=4, max_size=4).map(lambda v: np.array(v, dtype=np.float64)),
    st.lists(st.integers(-1, 5), min_size=4, max_size=4).map(lambda v: np.array(v, dtype=np.float64)),
)


@FUZZ
@given(label_values)
def test_labels_are_read_exactly_or_refused(tmp_path, values):
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1]], dtype=float)
    f = np.array([[0, 1, 2], [0, 2, 3], [0, 1, 4], [1, 2, 4]])
    path = tmp_path / "labels.ply"
    write_ply(path, v, f, face_properties={"gt_plane": values})
    ply = read_ply(path)
    try:
        label = ply.face_label("gt_plane")
    except PlyError as exc:
        assert str(exc).startswith(f"{path}: face property 'gt_plane'"), exc
        as_float = np.asarray(values, dtype=np.float64)
        # refused only for a reason: a non-integer, non-finite or too large value
        assert not (np.isfinite(as_float).all() and (as_float == np.round(as_float)).all()
                    and (np.abs(as_float) <= 2**53).all())
        return
    assert label.dtype == np.int64
    assert np.array_equal(label, np.asarray(values).astype(np.int64))  # exact: nothing truncated
    assert np.array_equal(label.astype(np.float64), np.asarray(values, dtype=np.float64))
