"""Headless ray-cast renders of per-face coloured meshes (rooftops.core.render)."""

from __future__ import annotations

import cv2  # isort: skip

import numpy as np
import pytest

from rooftops.config import RenderConfig
from rooftops.core.render import render_faces, render_png, write_png

SMALL = RenderConfig(width=160, height=120)

RED = (255, 0, 0)
GREEN = (0, 255, 0)
BLUE = (0, 0, 255)
YELLOW = (255, 255, 0)
CYAN = (0, 255, 255)
MAGENTA = (255, 0, 255)


def cube():
    """Unit cube: vertices (8, 3), faces (12, 3), side (12,) 0..5 = +z, -z, +x, -x, +y, -y."""
    vertices = np.array([[x, y, z] for x in (0.0, 1.0) for y in (0.0, 1.0) for z in (0.0, 1.0)])
    index = {tuple(v.astype(int)): i for i, v in enumerate(vertices)}
    quads = [
        [(0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)],  # +z
        [(0, 0, 0), (0, 1, 0), (1, 1, 0), (1, 0, 0)],  # -z
        [(1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 0, 1)],  # +x
        [(0, 0, 0), (0, 0, 1), (0, 1, 1), (0, 1, 0)],  # -x
        [(0, 1, 0), (0, 1, 1), (1, 1, 1), (1, 1, 0)],  # +y (north)
        [(0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1)],  # -y (south)
    ]
    q = np.array([[index[c] for c in quad] for quad in quads])
    faces = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]], axis=1).reshape(-1, 3)
    side = np.repeat(np.arange(6), 2)
    return vertices, faces, side


def side_colours(side):
    return np.array([RED, GREEN, BLUE, YELLOW, CYAN, MAGENTA], dtype=np.uint8)[side]


def is_white(image):
    return (image == 255).all(axis=2)


def is_dark(image):
    return (image < 48).all(axis=2)


def red_dominant(image):
    rgb = image.astype(int)
    return (rgb[..., 0] > 60) & (rgb[..., 0] > 3 * rgb[..., 1] + 10) & (rgb[..., 0] > 3 * rgb[..., 2] + 10)


def test_shape_dtype_and_white_background():
    vertices, faces, side = cube()
    image = render_faces(vertices, faces, side_colours(side), SMALL)
    assert image.shape == (120, 160, 3)
    assert image.dtype == np.uint8
    # the sphere around the cube fits the view, so the frame edge is background
    border = np.concatenate([image[0], image[-1], image[:, 0], image[:, -1]])
    assert (border == 255).all()
    covered = ~is_white(image)
    assert 0.05 < covered.mean() < 0.6
    # the cube is centred in the frame
    rows, cols = np.nonzero(covered)
    assert abs(rows.mean() - 60) < 15 and abs(cols.mean() - 80) < 15


def test_red_face_seen_from_above_and_not_from_below():
    vertices, faces, side = cube()
    colours = np.full((len(faces), 3), 200, dtype=np.uint8)
    colours[side == 0] = RED  # the top
    above = render_faces(vertices, faces, colours, SMALL)
    below = render_faces(vertices, faces, colours, RenderConfig(width=160, height=120, elevation_deg=-35.0))
    assert red_dominant(above).sum() > 300
    assert red_dominant(below).sum() == 0
    # shading: a lit face never goes black, and never exceeds its colour
    red = above[red_dominant(above)]
    assert red[:, 0].min() >= 80 and (red[:, 1:] == 0).all()


def test_azimuth_is_clockwise_from_north():
    vertices, faces, side = cube()
    colours = side_colours(side)
    for azimuth, seen, hidden in [(0.0, 4, 5), (90.0, 2, 3), (180.0, 5, 4), (270.0, 3, 2)]:
        config = RenderConfig(width=160, height=120, azimuth_deg=azimuth, elevation_deg=20.0)
        image = render_faces(vertices, faces, colours, config)
        for s, visible in [(seen, True), (hidden, False)]:
            # shading only scales the colour: compare channel patterns
            pattern = image.astype(int) > 20
            match = (pattern == (np.array(colours[2 * s]) > 0)).all(axis=2) & ~is_white(image)
            assert (match.sum() > 200) == visible, (azimuth, s)


def test_top_view_has_north_up_and_east_right():
    # two triangles: a red one north-east, a blue one south-west
    vertices = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]])
    faces = np.array([[1, 3, 2], [0, 1, 2]])
    colours = np.array([RED, BLUE], dtype=np.uint8)
    image = render_faces(vertices, faces, colours, RenderConfig(width=160, height=120, elevation_deg=90.0))
    red_rows, red_cols = np.nonzero(red_dominant(image))
    blue_rows, blue_cols = np.nonzero((image[..., 2] > 60) & (image[..., 0] < 10))
    assert len(red_rows) > 300 and len(blue_rows) > 300
    assert red_rows.mean() < blue_rows.mean()  # north is up
    assert red_cols.mean() > blue_cols.mean()  # east is right


def test_winding_does_not_change_shading():
    vertices, faces, side = cube()
    colours = side_colours(side)
    image = render_faces(vertices, faces, colours, SMALL)
    flipped = render_faces(vertices, faces[:, ::-1], colours, SMALL)
    np.testing.assert_array_equal(image, flipped)


def test_large_absolute_coordinates_render_like_local_ones():
    vertices, faces, side = cube()
    colours = side_colours(side)
    local = render_faces(vertices, faces, colours, SMALL, outline_labels=side)
    utm = render_faces(vertices + [451_234.5, 5_412_345.25, 312.0], faces, colours, SMALL, outline_labels=side)
    # recentred in float64 before the float32 scene: at most a few edge pixels move
    assert (local != utm).any(axis=2).sum() <= 5


def test_outlines_add_dark_pixels_along_segment_boundaries():
    vertices, faces, side = cube()
    colours = side_colours(side)
    plain = render_faces(vertices, faces, colours, SMALL)
    silhouette = render_faces(vertices, faces, colours, SMALL, outline_labels=np.zeros(len(faces), int))
    segments = render_faces(vertices, faces, colours, SMALL, outline_labels=side)
    assert is_dark(plain).sum() == 0
    assert is_dark(silhouette).sum() > 50  # border against the background
    # a face labelled -1 (e.g. "unassigned") still borders the background
    unassigned = render_faces(vertices, faces, colours, SMALL, outline_labels=np.full(len(faces), -1))
    np.testing.assert_array_equal(unassigned, silhouette)
    assert is_dark(segments).sum() > is_dark(silhouette).sum() + 30  # plus the cube's edges
    # the two triangles of a side share a label: no line along their diagonal
    assert is_dark(render_faces(vertices, faces, colours, SMALL, outline_labels=np.arange(len(faces)))).sum() > (
        is_dark(segments).sum()
    )
    # outlines only darken mesh pixels, the background stays white
    assert (is_white(plain) == is_white(segments)).all()


def test_empty_mesh_is_all_background():
    image = render_faces(np.zeros((0, 3)), np.zeros((0, 3), int), np.zeros((0, 3), np.uint8), SMALL)
    assert image.shape == (120, 160, 3) and (image == 255).all()


def test_mismatched_colours_are_rejected():
    vertices, faces, side = cube()
    with pytest.raises(ValueError):
        render_faces(vertices, faces, side_colours(side)[:5], SMALL)


def test_write_png_round_trips(tmp_path):
    vertices, faces, side = cube()
    image = render_faces(vertices, faces, side_colours(side), SMALL, outline_labels=side)
    path = tmp_path / "cube.png"
    write_png(path, image)
    back = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert back is not None
    np.testing.assert_array_equal(back[..., ::-1], image)


def test_render_png_writes_the_render(tmp_path):
    vertices, faces, side = cube()
    path = tmp_path / "cube.png"
    render_png(path, vertices, faces, side_colours(side), SMALL)
    back = cv2.imread(str(path), cv2.IMREAD_COLOR)[..., ::-1]
    np.testing.assert_array_equal(back, render_faces(vertices, faces, side_colours(side), SMALL))


def test_write_png_into_missing_directory_raises(tmp_path):
    path = tmp_path / "missing" / "out.png"
    with pytest.raises(OSError) as error:
        write_png(path, np.zeros((4, 4, 3), np.uint8))
    assert str(path) in str(error.value)
    assert not path.parent.exists()
