"""A synthetic oblique UAV dataset with exact ground truth: ``rooftops synth``.

Layout of DIR::

    images/<camera>/<exposure>.jpg   5-camera rig images, EXIF focal length + GPS (unless
                                     flight.gps is false) + Orientation (imaging.exif_orientation
                                     other than 1; the pixels are the sensor's either way)
    images/rig_config.json           the rig in COLMAP's rig-config format (image_prefix
                                     <camera>/, nadir the reference sensor, the exact
                                     cam_from_rig poses of gt/sparse/rigs.txt): where
                                     `rooftops reconstruct` looks for a rig of the images
    gt/scene.ply                     scene mesh, int face properties building, kind,
                                     gt_plane (roof-plane id, -1 elsewhere), material
    gt/sparse/                       the true cameras in COLMAP's text model (cameras,
                                     images, rigs, frames; same local frame)
    gt/depth/<camera>_<exposure>.npy depth maps (float32, along the optical axis, 0 = sky)
    gcp_list.txt                     with scene.gcps > 0: the ground markers' observations in
                                     OpenDroneMap's format (EPSG line, then per observation
                                     "geo_x geo_y geo_z pixel_x pixel_y image_name gcp_name";
                                     UTM zone of the origin; ODM pixels = COLMAP coordinates
                                     - 0.5; see rooftops.synth.markers)
    manual_counts.csv                roof planes per building, for `rooftops evaluate --counts`
    contact.jpg                      contact sheet: each camera's view nearest the buildings
    dataset.json                     everything above: generator version, seed, configuration,
                                     scene, geographic origin, flight, images with their GPS

The local frame is metric ENU (x east, y north, z up) about the geographic
origin of ``dataset.json``.  Generation is deterministic: the same
configuration and seed give byte-identical files.
"""

from __future__ import annotations

# cv2 before anything that may import pycolmap (project rule)
import cv2  # isort: skip

import csv
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from rooftops import __version__
from rooftops.config import ConfigError, SynthConfig, to_dict
from rooftops.core.outputs import atomic_output
from rooftops.core.plyio import write_labelled_ply
from rooftops.core.render import segment_colours
from rooftops.synth.flight import (
    CAMERAS,
    FlightPlan,
    flight_plan,
    rig_cameras,
    sensor_from_rig,
)
from rooftops.synth.scene import (
    SCENE_KINDS,
    Scene,
    SceneSpec,
    build_scene,
)

#: the fixed capture time written to EXIF (deterministic output)
CAPTURE_DATETIME = "2026:06:21 12:00:00"
#: contact-sheet thumbnails are this wide (px)
THUMB_WIDTH = 480
#: EXIF FocalPlaneResolutionUnit for millimetres
EXIF_UNIT_MM = 4
#: the rig configuration beside the images (COLMAP's rig-config JSON; the name
#: ``rooftops reconstruct`` looks for in an image folder)
RIG_CONFIG_NAME = "rig_config.json"
#: OpenDroneMap's ground-control-point file, beside images/ (the image folder's parent)
GCP_LIST_NAME = "gcp_list.txt"


def focal_plane_tags(cam) -> dict:
    """EXIF focal-plane resolution (px per mm), from which COLMAP's focal-length prior
    is exact (FocalLengthIn35mmFilm holds whole millimetres only: ~2 % off)."""
    px_per_mm = cam.width / cam.sensor_width_mm
    return {"FocalPlaneXResolution": px_per_mm, "FocalPlaneYResolution": px_per_mm, "FocalPlaneResolutionUnit": EXIF_UNIT_MM}


def image_name(camera: str, exposure: int) -> str:
    return f"{camera}/{exposure:04d}.jpg"


def generate(out, scene_spec: SceneSpec, config: SynthConfig = SynthConfig(), name: str = "dataset", progress=True) -> dict:
    """Render the dataset into ``out`` (atomically: a failed run leaves nothing); returns dataset.json's content."""
    from rooftops.core.colmap_model import RigModel, write_model
    from rooftops.core.exif import write_jpeg
    from rooftops.core.geodesy import enu_to_wgs84
    from rooftops.synth.imaging import SceneRenderer
    from rooftops.synth.markers import marker_observations, write_gcp_list

    log = (lambda msg: print(f"[rooftops synth] {msg}", file=sys.stderr, flush=True)) if progress else (lambda msg: None)
    t0 = time.perf_counter()
    scene = build_scene(scene_spec, config.scene.edge_length)
    fp = np.concatenate(scene.footprints)
    plan = flight_plan(fp.min(axis=0), fp.max(axis=0), config.rig, config.flight, config.seed)
    cams = rig_cameras(config.rig)
    origin = (config.scene.latitude, config.scene.longitude, config.scene.altitude)
    log(f"{name}: {len(scene.faces)} faces, {len(scene_spec.buildings)} building(s), {plan.n_images} images "
        f"({len(plan.exposures)} exposures x {len(CAMERAS)} cameras) at {plan.altitude:.1f} m")
    im = config.imaging
    markers = dataset_markers(scene, plan, config)
    renderer = SceneRenderer(scene.vertices, scene.faces, scene.material, config.seed,
                             sun_azimuth_deg=im.sun_azimuth_deg, sun_elevation_deg=im.sun_elevation_deg, shadows=im.shadows,
                             markers=markers[:, :2], marker_size=config.scene.gcp_size_m,
                             ground_period=config.scene.ground_period_m)
    orientation = im.exif_orientation if im.exif_orientation != 1 else None
    depth_at = set(np.linspace(0, plan.n_images - 1, im.depth_views).round().astype(int).tolist()) if im.depth_views else set()
    centres = np.array([e.centre for e in plan.exposures])
    roof = scene.vertices[scene.faces[scene.plane >= 0].reshape(-1)]
    best_view = contact_views(plan, cams, np.r_[fp.mean(axis=0), roof[:, 2].mean() if len(roof) else 0.0])
    gps = enu_to_wgs84(centres, origin)
    with atomic_output(out, "synth") as tmp:
        images, k = [], 0
        thumbs = {}
        for e in plan.exposures:
            for cam_name in CAMERAS:
                cam, pose = cams[cam_name], e.poses[cam_name]
                image, depth = renderer.render(cam, pose, im.samples)
                rel = image_name(cam_name, e.index)
                (tmp / "images" / cam_name).mkdir(parents=True, exist_ok=True)
                write_jpeg(tmp / "images" / rel, image, focal_mm=cam.focal_mm, focal_35mm=None,
                           gps=tuple(float(x) for x in gps[e.index]) if config.flight.gps else None,
                           model=f"synthetic-rig-{cam_name}", datetime=CAPTURE_DATETIME, quality=im.jpeg_quality,
                           orientation=orientation, extra=focal_plane_tags(cam))
                if k in depth_at:
                    (tmp / "gt" / "depth").mkdir(parents=True, exist_ok=True)
                    np.save(tmp / "gt" / "depth" / f"{cam_name}_{e.index:04d}.npy", depth)
                if e.index == best_view[cam_name]:
                    thumbs[cam_name] = image
                images.append({"id": k + 1, "name": rel, "camera": cam_name, "exposure": e.index, "line": e.line,
                               "gps": [float(x) for x in gps[e.index]], "centre": [float(x) for x in e.centre],
                               "depth": f"gt/depth/{cam_name}_{e.index:04d}.npy" if k in depth_at else None})
                k += 1
            log(f"exposure {e.index + 1}/{len(plan.exposures)} ({k} images, {time.perf_counter() - t0:.1f} s)")

        # ground truth: scene mesh, cameras, counts
        (tmp / "gt").mkdir(exist_ok=True)
        write_labelled_ply(tmp / "gt" / "scene.ply", scene.vertices, scene.faces,
                           {"building": scene.building, "kind": scene.kind, "gt_plane": scene.plane, "material": scene.material},
                           segment_colours(scene.plane))
        cam_ids = {c: i + 1 for i, c in enumerate(CAMERAS)}
        entries = [(img["id"], cam_ids[img["camera"]], img["name"], plan.exposures[img["exposure"]].poses[img["camera"]]) for img in images]
        by_frame: dict[int, dict[int, int]] = {}
        for img in images:
            by_frame.setdefault(img["exposure"], {})[cam_ids[img["camera"]]] = img["id"]
        rel_poses = sensor_from_rig(plan)
        rig = RigModel({cam_ids[c]: rel_poses[c] for c in CAMERAS},
                       [(f + 1, by_frame[f], plan.exposures[f].poses["nadir"]) for f in sorted(by_frame)])
        write_model(tmp / "gt" / "sparse", {cam_ids[c]: cams[c] for c in CAMERAS}, entries, rig)
        write_rig_config(tmp / "images" / RIG_CONFIG_NAME, tmp / "gt" / "sparse", {cam_ids[c]: f"{c}/" for c in CAMERAS})
        rows = building_counts(scene, name)
        with open(tmp / "manual_counts.csv", "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=["model", "manual_planes", "archetype"])
            writer.writeheader()
            writer.writerows(rows)
        write_contact_sheet(tmp / "contact.jpg", thumbs)
        gcps = None
        if len(markers):
            views = [(img["name"], img["camera"], cams[img["camera"]], plan.exposures[img["exposure"]].poses[img["camera"]])
                     for img in images]
            sc = config.scene
            obs = marker_observations(renderer, views, markers, sc.gcp_size_m, sc.gcp_max_views, sc.gcp_pixel_noise_px,
                                      config.seed)
            gcps = gcp_record(markers, origin, obs)
            write_gcp_list(tmp / GCP_LIST_NAME, gcps["gcp_list"]["crs"], np.array([g["crs_xyz"] for g in gcps["gcps"]]),
                           [g["name"] for g in gcps["gcps"]], obs)
            few = [g["name"] for g in gcps["gcps"] if g["observations"] < 2]
            log(f"{len(markers)} ground control points, {len(obs)} observations -> {GCP_LIST_NAME}"
                + (f" (seen in fewer than 2 images: {', '.join(few)})" if few else ""))
        record = dataset_record(name, scene, plan, config, origin, images, rows, cams, gcps)
        (tmp / "dataset.json").write_text(json.dumps(record, indent=1))
    log(f"done: {plan.n_images} images in {time.perf_counter() - t0:.1f} s -> {out}")
    return record


def dataset_markers(scene: Scene, plan: FlightPlan, config: SynthConfig) -> np.ndarray:
    """(g, 3) ENU centres of the ground-control markers (``scene.gcps`` of them;
    (0, 3) when none), placed over the flown area (the exposure centres' extent)."""
    from rooftops.synth.markers import place_markers

    if config.scene.gcps <= 0:
        return np.zeros((0, 3))
    if not scene.spec.terrain.flat:
        raise ConfigError("scene.gcps: the ground control markers are painted on level ground (z = 0); "
                         "this scene has terrain (scene.slope_deg, embankments or mounds)")
    centres = np.array([e.centre for e in plan.exposures])
    return place_markers(scene, centres[:, :2].min(axis=0), centres[:, :2].max(axis=0), config.scene.gcps,
                         config.scene.gcp_size_m, config.seed)


def gcp_record(markers: np.ndarray, origin, observations) -> dict:
    """dataset.json's ``gcps`` (per marker: ``name``, ``enu`` (3,) m, ``wgs84`` (lat,
    lon deg, ellipsoidal height m), ``crs`` (the UTM zone of the origin,
    ``EPSG:<code>``), ``crs_xyz`` (easting, northing, height m) and its number of
    ``observations``) and ``gcp_list`` (file, crs, pixel convention, observations)."""
    from rooftops.core.geodesy import enu_to_wgs84
    from rooftops.core.georef import crs_name, utm_crs, wgs84_to_crs
    from rooftops.synth.markers import ODM_PIXEL_SHIFT, marker_names

    crs = utm_crs(origin[0], origin[1])
    name = crs_name(crs)
    lla = enu_to_wgs84(markers, origin).reshape(-1, 3)
    geo = wgs84_to_crs(lla, crs).reshape(-1, 3)
    counts = np.bincount(np.array([o.marker for o in observations], dtype=int), minlength=len(markers))
    return {
        "gcps": [{"name": n, "enu": [float(v) for v in markers[i]], "wgs84": [float(v) for v in lla[i]], "crs": name,
                  "crs_xyz": [float(v) for v in geo[i]], "observations": int(counts[i])}
                 for i, n in enumerate(marker_names(len(markers)))],
        "gcp_list": {"file": GCP_LIST_NAME, "crs": name, "observations": len(observations),
                     "pixel_convention": f"OpenDroneMap/OpenSfM: COLMAP image coordinates - {ODM_PIXEL_SHIFT} "
                                         "(pixel (0, 0) is the centre of the top-left pixel)"},
    }


def write_rig_config(path: Path, model: Path, prefixes: dict[int, str]) -> None:
    """The multi-camera rig of the COLMAP model ``model`` as COLMAP rig-config
    JSON (``pycolmap.read_rig_config``): per rig, the reference sensor first,
    then the others by camera id with their ``cam_from_rig`` pose as written
    in rigs.txt (rotation [w, x, y, z]).  prefixes: {camera_id: image prefix}."""
    import pycolmap

    rec = pycolmap.Reconstruction(str(model))
    configs = []
    for r in sorted((r for r in rec.rigs.values() if r.num_sensors() > 1), key=lambda r: r.rig_id):
        cameras = [{"image_prefix": prefixes[int(r.ref_sensor_id.id)], "ref_sensor": True}]
        for sensor, pose in sorted(r.non_ref_sensors.items(), key=lambda kv: kv[0].id):
            x, y, z, w = (float(v) for v in pose.rotation.quat)
            cameras.append({"image_prefix": prefixes[int(sensor.id)], "cam_from_rig_rotation": [w, x, y, z],
                            "cam_from_rig_translation": [float(v) for v in pose.translation]})
        configs.append({"cameras": cameras})
    path.write_text(json.dumps(configs, indent=2) + "\n")


def building_counts(scene: Scene, name: str) -> list[dict]:
    """One row per building: its roof planes as a person would count them."""
    many = len(scene.spec.buildings) > 1
    return [
        {"model": f"{name}_{b}" if many else name, "manual_planes": n, "archetype": bs.archetype}
        for b, (bs, n) in enumerate(zip(scene.spec.buildings, scene.planes_per_building))
    ]


def contact_views(plan: FlightPlan, cams: dict, target: np.ndarray) -> dict[str, int]:
    """Per camera, the exposure that sees the target point (3,) nearest its image centre."""
    out = {}
    for cam_name in CAMERAS:
        cam = cams[cam_name]
        pts = np.array([e.poses[cam_name].to_camera(target[None])[0] for e in plan.exposures])
        uv = cam.project(np.where(pts[:, 2:3] > 0, pts, 1.0))
        off = np.hypot(uv[:, 0] - cam.cx, uv[:, 1] - cam.cy)
        out[cam_name] = int(np.argmin(np.where(pts[:, 2] > 0, off, np.inf)))
    return out


def write_contact_sheet(path: Path, thumbs: dict) -> None:
    """A row of the rig's views (nadir first), labelled, as one JPEG."""
    tiles = []
    for cam_name in CAMERAS:
        if cam_name not in thumbs:
            continue
        img = thumbs[cam_name]
        h = int(round(img.shape[0] * THUMB_WIDTH / img.shape[1]))
        t = cv2.resize(img, (THUMB_WIDTH, h), interpolation=cv2.INTER_AREA)
        cv2.putText(t, cam_name, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 2, cv2.LINE_AA)
        tiles.append(t)
    if tiles:
        sheet = np.concatenate(tiles, axis=1)
        cv2.imwrite(str(path), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 88])


def dataset_record(name, scene: Scene, plan: FlightPlan, config: SynthConfig, origin, images, rows, cams, gcps=None) -> dict:
    files = {"images": "images/", "rig_config": f"images/{RIG_CONFIG_NAME}", "scene_mesh": "gt/scene.ply", "colmap_model": "gt/sparse/",
             "depth_maps": "gt/depth/", "manual_counts": "manual_counts.csv", "contact_sheet": "contact.jpg"}
    if gcps is not None:
        files["gcp_list"] = GCP_LIST_NAME
    record = {
        "format": "rooftops.synthetic",
        "format_version": 1,
        "generator": f"rooftops {__version__}",
        "name": name,
        "seed": config.seed,
        "config": to_dict(config),
        "origin": {"latitude": origin[0], "longitude": origin[1], "altitude": origin[2], "frame": "ENU, metres"},
        "scene": {
            "buildings": [_jsonable(asdict(b)) for b in scene.spec.buildings],
            "trees": scene.spec.trees, "cars": scene.spec.cars,
            "faces": int(len(scene.faces)), "kinds": list(SCENE_KINDS),
            "roof_planes": [int(n) for n in scene.planes_per_building],
            "footprints": [f.round(4).tolist() for f in scene.footprints],
            **_village_record(scene.spec),
        },
        "flight": {
            "altitude": plan.altitude, "along_spacing": plan.along_spacing, "line_spacing": plan.line_spacing,
            "front_overlap": plan.front_overlap, "side_overlap": plan.side_overlap,
            "exposures": len(plan.exposures), "images": plan.n_images,
            "gps_exif": bool(config.flight.gps), "exif_orientation": int(config.imaging.exif_orientation),
        },
        "cameras": {c: {"model": cam.model, "width": cam.width, "height": cam.height, "params": cam.params,
                        "focal_mm": cam.focal_mm} for c, cam in cams.items()},
        "images": images,
        "files": files,
        "counts": rows,
    }
    if gcps is not None:
        record.update(gcps)
    return record


def _village_record(spec: SceneSpec) -> dict:
    """dataset.json's terrain, roads, trees and cars of a village (nothing for a street on level ground)."""
    if not (spec.roads or spec.tree_list or spec.car_list or not spec.terrain.flat):
        return {}
    return {"terrain": _jsonable(asdict(spec.terrain)), "roads": _jsonable(spec.roads),
            "tree_list": _jsonable(spec.tree_list), "car_list": _jsonable(spec.car_list)}


def write_scene_mesh(path, scene: Scene, vertex_colours: bool = True) -> Path:
    """The scene mesh with its ground truth, without rendering anything: gt/scene.ply's
    face properties (building, kind, gt_plane, material) and face colours, plus (with
    ``vertex_colours``) the materials' plain colours per vertex
    (:func:`rooftops.synth.scene.scene_colours`), so that ``rooftops tiles`` can run
    its vegetation test on it.  Get the scene with
    :func:`rooftops.synth.presets.preset_scene`."""
    from rooftops.core.plyio import write_ply
    from rooftops.synth.scene import scene_colours

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_ply(path, scene.vertices, scene.faces,
                     face_properties={"building": scene.building, "kind": scene.kind, "gt_plane": scene.plane,
                                      "material": scene.material},
                     face_colours=segment_colours(scene.plane), vertex_colours=scene_colours(scene) if vertex_colours else None)


def _jsonable(x):
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    return x


def render_contact_sheet(path, scene_spec: SceneSpec, config: SynthConfig = SynthConfig()) -> Path:
    """Only the contact sheet of a dataset (the five views of :func:`contact_views`), for documentation."""
    from rooftops.synth.imaging import SceneRenderer

    scene = build_scene(scene_spec, config.scene.edge_length)
    fp = np.concatenate(scene.footprints)
    plan = flight_plan(fp.min(axis=0), fp.max(axis=0), config.rig, config.flight, config.seed)
    cams = rig_cameras(config.rig)
    im = config.imaging
    markers = dataset_markers(scene, plan, config)
    renderer = SceneRenderer(scene.vertices, scene.faces, scene.material, config.seed,
                             sun_azimuth_deg=im.sun_azimuth_deg, sun_elevation_deg=im.sun_elevation_deg, shadows=im.shadows,
                             markers=markers[:, :2], marker_size=config.scene.gcp_size_m,
                             ground_period=config.scene.ground_period_m)
    roof = scene.vertices[scene.faces[scene.plane >= 0].reshape(-1)]
    views = contact_views(plan, cams, np.r_[fp.mean(axis=0), roof[:, 2].mean() if len(roof) else 0.0])
    thumbs = {c: renderer.render(cams[c], plan.exposures[views[c]].poses[c], im.samples)[0] for c in CAMERAS}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_contact_sheet(path, thumbs)
    return path
