"""EXIF orientation: every stage reads pixels as stored, as COLMAP does (issue 12)."""

import re
from pathlib import Path

import cv2  # noqa: F401  (before pycolmap)
import numpy as np
import pytest
from PIL import Image

from rooftops.config import ImagesConfig
from rooftops.core.camera import Camera, Pose
from rooftops.core.exif import read_orientation, write_jpeg
from rooftops.recon.images import ReconstructError, read_image, scan_images
from rooftops.recon.views import load_views

#: stored (raw) size of the test images: non-square, so that a turn shows
W, H = 96, 64
PACKAGE = Path(__file__).resolve().parents[1] / "rooftops"


def _pattern(seed: int) -> np.ndarray:
    """(H, W, 3) uint8 RGB, smooth enough to survive JPEG, different per seed and asymmetric."""
    rng = np.random.default_rng(seed)
    coarse = rng.integers(0, 256, size=(H // 8, W // 8, 3), dtype=np.uint8)
    img = cv2.resize(coarse, (W, H), interpolation=cv2.INTER_LINEAR)
    img[:8, :16] = (255, 0, 0)  # a red block top left: any turn or flip moves it
    return img


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("orient")
    (d / "cam").mkdir()
    for k, orientation in enumerate((3, 6, 8, None)):
        write_jpeg(d / "cam" / f"{k:04d}.jpg", _pattern(k), focal_mm=8.8, focal_35mm=24, orientation=orientation)
    return d


def test_orientation_tag_written_and_read(folder):
    tags = [read_orientation(p) for p in sorted((folder / "cam").glob("*.jpg"))]
    assert tags == [3, 6, 8, 1]
    with pytest.raises(ValueError, match="Orientation"):
        write_jpeg(folder / "bad.jpg", _pattern(0), focal_mm=8.8, focal_35mm=None, orientation=9)


def test_opencv_default_turns_but_read_image_does_not(folder):
    """The trap the issue fell into: plain cv2.imread turns 6 and 8 to portrait."""
    p = folder / "cam" / "0001.jpg"  # orientation 6
    assert cv2.imread(str(p)).shape[:2] == (W, H)
    assert read_image(p).shape == (H, W, 3) and read_image(p, colour=False).shape == (H, W)


def test_scan_reports_raw_size_and_orientation(folder):
    s = scan_images(folder, ImagesConfig(min_size=32))
    assert len(s.images) == 4
    for im in s.images:
        assert (im.width, im.height) == (W, H), im.name
        with Image.open(im.path) as pil:  # Pillow without exif_transpose: the raw size
            assert pil.size == (W, H)
    assert [im.orientation for im in s.images] == [3, 6, 8, 1]
    assert [r["orientation"] for r in (im.row() for im in s.images)] == [3, 6, 8, 1]
    note = s.orientation_note()
    assert note is not None and "3 of 4" in note and "pixels read as stored, as COLMAP does; the tag is ignored" in note


def test_view_loader_reads_raw_pixels_and_accepts_raw_camera(folder):
    cam = Camera(W, H, 80.0, 80.0, W / 2, H / 2)
    pose = Pose(np.eye(3), np.zeros(3))
    names = [f"cam/{k:04d}.jpg" for k in range(4)]
    views = load_views({1: cam}, [(k + 1, 1, n, pose) for k, n in enumerate(names)], folder, 4096)
    for v, n in zip(views, names):
        p = folder / n
        raw_cv = cv2.cvtColor(cv2.imread(str(p), cv2.IMREAD_IGNORE_ORIENTATION | cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        with Image.open(p) as pil:
            raw_pil = np.asarray(pil.convert("RGB"))
        assert v.image.shape == (H, W, 3)
        assert np.array_equal(v.image, raw_cv)
        # Pillow's and OpenCV's JPEG decoders may differ by a level of IDCT rounding
        assert np.abs(v.image.astype(int) - raw_pil.astype(int)).max() <= 2
        block = v.image[2:6, 3:12].astype(int)  # the red block stays top left (inside JPEG's chroma blur)
        assert (block[..., 0] - block[..., 1] > 100).all()
    # the turned size is refused (the crash of the issue, now caught by its message)
    turned = Camera(H, W, 80.0, 80.0, H / 2, W / 2)
    with pytest.raises(ValueError, match="camera 1 is 64x96"):
        load_views({1: turned}, [(1, 1, names[1], pose)], folder, 4096)


def test_read_image_error_names_the_file(tmp_path):
    bad = tmp_path / "broken.jpg"
    bad.write_bytes(b"not a jpeg")
    with pytest.raises(ReconstructError, match="broken.jpg"):
        read_image(bad)


def test_no_imread_without_ignore_orientation():
    """Every cv2.imread of the package ignores the EXIF orientation (no stage may read pixels turned)."""
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        text = path.read_text()
        for m in re.finditer(r"cv2\.imread\(", text):
            depth, end = 0, m.end() - 1
            for end in range(m.end() - 1, len(text)):  # the call's closing parenthesis
                depth += {"(": 1, ")": -1}.get(text[end], 0)
                if depth == 0:
                    break
            call = text[m.start() : end + 1]
            flags_named = re.search(r"IMREAD_IGNORE_ORIENTATION|READ_COLOUR|READ_GREY", call)
            if not flags_named:
                offenders.append(f"{path.relative_to(PACKAGE.parent)}:{text[: m.start()].count(chr(10)) + 1}: {call}")
    assert not offenders, "cv2.imread without IMREAD_IGNORE_ORIENTATION:\n" + "\n".join(offenders)
    # and READ_COLOUR / READ_GREY do carry the flag
    from rooftops.recon import images

    assert images.READ_COLOUR & cv2.IMREAD_IGNORE_ORIENTATION and images.READ_GREY & cv2.IMREAD_IGNORE_ORIENTATION
