"""Render speed of the synthetic image datasets (rooftops.synth.imaging).

Builds a small town block (four houses of about 15k faces each, a road with
cars, trees, a 320 m ground square), then renders ``--images`` views at
``--width`` x ``--height`` from a 5-camera UAV rig (nadir + four obliques
tilted 45 degrees) flown over it, and prints images per second and seconds
per image split into rays, shadows, texture and shading.  The first view of
each camera also pays for its ray grid (cached afterwards); that one-off cost
is reported apart.  ``--jpeg`` adds an in-memory JPEG encode per image (a
stand-in for the dataset writer), ``--out DIR`` writes the JPEGs.  Not a test.

    .venv/bin/python benchmarks/render_speed.py [--images 60] [--samples 2] [--full] [--jpeg] [--out DIR]
"""

from __future__ import annotations

# cv2 before anything that could import pycolmap (project rule)
import cv2  # isort: skip

import argparse
import json
import time
from pathlib import Path

import numpy as np

from rooftops.core.camera import Camera, Pose
from rooftops.synth.buildings import KINDS, building_mesh
from rooftops.synth.imaging import SceneRenderer
from rooftops.synth.texture import MATERIALS

#: material of each building face kind (KINDS order: ground, wall, roof, object)
KIND_MATERIAL = {"ground": "grass", "wall": "plaster", "roof": "roof_tiles", "object": "metal"}
#: houses: archetype, plan offset (m), roof material
HOUSES = (("gable", (-30.0, 8.0), "roof_tiles"), ("hip", (5.0, 8.0), "roof_tiles"),
          ("flat", (-30.0, -32.0), "roof_flat"), ("dormer", (5.0, -32.0), "metal"))
FACES_PER_HOUSE = 20_000
GROUND_HALF = 160.0  # m: the obliques see ~80 m beyond the flight
GROUND_Z = -0.02  # just below the houses' ground aprons
ROAD_Y, ROAD_HALF_WIDTH = -3.0, 4.0
CARS = ((-20.0, -4.5, 0.0), (-8.0, -1.5, 0.0), (3.0, -4.5, 0.0), (16.0, -1.5, 0.0), (27.0, -4.5, 0.0))
CAR_SIZE = (4.4, 1.8, 1.5)
TREES = ((-40.0, 25.0, 5.0), (-12.0, 30.0, 4.0), (30.0, 28.0, 5.5), (-42.0, -12.0, 4.5), (35.0, -15.0, 4.0))
#: rig: flying height (m), oblique tilt from nadir (deg), rows of the flight
ALTITUDE, TILT_DEG = 40.0, 45.0
CAMERA = {"fx": 1800.0, "fy": 1800.0, "k1": -0.03, "k2": 0.01, "p1": 0.0002, "p2": -0.0001}
JPEG_QUALITY = 92


def _material(name: str) -> int:
    return MATERIALS.index(name)


def _quad(x0, y0, x1, y1, z):
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def _box(centre, size):
    import trimesh

    box = trimesh.creation.box(extents=size)
    return np.asarray(box.vertices) + np.asarray(centre) + [0.0, 0.0, size[2] / 2.0], np.asarray(box.faces)


def _blob(centre, radius):
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=3, radius=radius)
    v = np.asarray(sphere.vertices)
    bumps = 1.0 + 0.12 * np.sin(3.1 * v[:, 0] + 1.3) * np.sin(2.7 * v[:, 1]) * np.sin(2.3 * v[:, 2] + 0.4)
    return v * bumps[:, None] + np.asarray(centre, float), np.asarray(sphere.faces)


def town() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """vertices (n, 3), faces (m, 3), face_material (m,) of the benchmark block."""
    parts = []
    for archetype, (dx, dy), roof in HOUSES:
        b = building_mesh(archetype, target_faces=FACES_PER_HOUSE)
        lookup = np.array([_material(roof if k == "roof" else KIND_MATERIAL[k]) for k in KINDS])
        parts.append((b.vertices + [dx, dy, 0.0], b.faces, lookup[b.kind]))
    g = GROUND_HALF
    for (y0, y1), name in (((-g, ROAD_Y - ROAD_HALF_WIDTH), "grass"), ((ROAD_Y - ROAD_HALF_WIDTH, ROAD_Y + ROAD_HALF_WIDTH), "asphalt"), ((ROAD_Y + ROAD_HALF_WIDTH, g), "grass")):
        v, f = _quad(-g, y0, g, y1, GROUND_Z)
        parts.append((v, f, np.full(len(f), _material(name))))
    for centre in CARS:
        v, f = _box(centre, CAR_SIZE)
        parts.append((v, f, np.full(len(f), _material("car"))))
    for x, y, r in TREES:
        v, f = _blob((x, y, r + 1.5), r)
        parts.append((v, f, np.full(len(f), _material("tree"))))
    vertices, faces, material, base = [], [], [], 0
    for v, f, m in parts:
        vertices.append(v)
        faces.append(f + base)
        material.append(m)
        base += len(v)
    return np.concatenate(vertices), np.concatenate(faces), np.concatenate(material)


def rig_poses(n_images: int) -> list[tuple[int, Pose]]:
    """(camera index 0..4, pose) of a 5-camera rig along a lawnmower path over the block."""
    n_stations = -(-n_images // 5)
    rows = max(1, round(np.sqrt(n_stations / 2)))
    per_row = -(-n_stations // rows)
    xs = np.linspace(-45.0, 45.0, per_row)
    ys = np.linspace(-35.0, 35.0, rows) if rows > 1 else np.zeros(1)
    tilt = np.radians(TILT_DEG)
    out = []
    for r, y in enumerate(ys):
        for x in (xs if r % 2 == 0 else xs[::-1]):
            centre = np.array([x, y, ALTITUDE])
            out.append((0, Pose.look_at(centre, (0.0, 0.0, -1.0))))
            for k, az in enumerate((0.0, 90.0, 180.0, 270.0)):  # N, E, S, W obliques
                a = np.radians(az)
                forward = (np.sin(tilt) * np.sin(a), np.sin(tilt) * np.cos(a), -np.cos(tilt))
                out.append((k + 1, Pose.look_at(centre, forward)))
    return out[:n_images]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--images", type=int, default=60)
    parser.add_argument("--width", type=int, default=1600)
    parser.add_argument("--height", type=int, default=1200)
    parser.add_argument("--samples", type=int, default=2)
    parser.add_argument("--full", action="store_true", help="supersample every pixel (not only edges)")
    parser.add_argument("--no-shadows", action="store_true")
    parser.add_argument("--jpeg", action="store_true", help="also encode each image as JPEG (in memory)")
    parser.add_argument("--out", type=Path, help="write the JPEGs here")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    t = time.perf_counter()
    vertices, faces, material = town()
    renderer = SceneRenderer(vertices, faces, material, seed=args.seed, shadows=not args.no_shadows)
    build_s = time.perf_counter() - t
    scale = args.width / 1600.0
    cams = [
        Camera(args.width, args.height, CAMERA["fx"] * scale, CAMERA["fy"] * scale, args.width / 2.0 + 3.2 * k, args.height / 2.0 - 2.1 * k,
               CAMERA["k1"], CAMERA["k2"], CAMERA["p1"], CAMERA["p2"])
        for k in range(5)
    ]  # five bodies of one model: principal points differ slightly
    print(f"scene: {len(faces):,d} faces, built in {build_s:.2f} s; {args.images} images {args.width}x{args.height}, "
          f"samples {args.samples}{' (every pixel)' if args.full else ' (adaptive)'}, shadows {not args.no_shadows}", flush=True)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)

    stages = ("rays", "shadows", "texture", "shading")
    steady = {k: [] for k in stages + ("total", "jpeg")}
    first = []
    seen = set()
    supersampled = []
    start = time.perf_counter()
    for i, (c, pose) in enumerate(rig_poses(args.images)):
        image, _ = renderer.render(cams[c], pose, samples=args.samples, adaptive=not args.full)
        timing = dict(renderer.timings)
        jpeg_s = 0.0
        if args.jpeg or args.out:
            t = time.perf_counter()
            _, buf = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
            jpeg_s = time.perf_counter() - t
            if args.out:
                (args.out / f"img_{i:03d}_cam{c}.jpg").write_bytes(buf.tobytes())
        if c in seen:
            for k in stages + ("total",):
                steady[k].append(timing[k])
            steady["jpeg"].append(jpeg_s)
        else:
            seen.add(c)
            first.append(timing["total"])
        supersampled.append(renderer.supersampled / (args.width * args.height))
    wall = time.perf_counter() - start

    mean = {k: float(np.mean(v)) if v else float("nan") for k, v in steady.items()}
    print(f"wall {wall:.1f} s for {args.images} images: {args.images / wall:.2f} images/s, {wall / args.images:.3f} s/image "
          f"(everything, first views included)")
    print(f"steady state (cached ray grid): {mean['total']:.3f} s/image render = rays {mean['rays']:.3f} + shadows {mean['shadows']:.3f}"
          f" + texture {mean['texture']:.3f} + shading {mean['shading']:.3f}"
          + (f"; jpeg encode {mean['jpeg']:.3f}" if args.jpeg or args.out else ""))
    print(f"first view per camera (ray grid built): {np.mean(first):.3f} s each, {len(first)} cameras; "
          f"supersampled pixels {100 * np.mean(supersampled):.1f} %")
    print(json.dumps({"images": args.images, "wall_s": round(wall, 2), "s_per_image": round(wall / args.images, 3),
                      "steady_s": {k: round(v, 4) for k, v in mean.items()}, "first_view_s": round(float(np.mean(first)), 3),
                      "supersampled_share": round(float(np.mean(supersampled)), 4), "faces": len(faces)}))


if __name__ == "__main__":
    main()
