"""COLMAP models (cameras, posed images, rigs) written and read with pycolmap.

- :func:`reconstruction`: a :class:`pycolmap.Reconstruction` holding the
  cameras, the images with their poses, and the rig and frames when given;
- :func:`write_model`: that reconstruction written with COLMAP's own text
  writer: ``cameras.txt``, ``images.txt`` (empty POINTS2D lines),
  ``points3D.txt`` (empty), ``rigs.txt`` and ``frames.txt`` (COLMAP >= 3.12);
- :func:`read_model`: a model folder (text or binary) read back by pycolmap as
  :class:`~rooftops.core.camera.Camera`, :class:`~rooftops.core.camera.Pose`
  and :class:`RigModel`.

Rigs (COLMAP >= 3.12): a rig has one reference sensor, whose frame is the rig
frame, and other sensors at fixed ``sensor_from_rig`` poses; a frame is one
exposure of the rig, posed by ``rig_from_world``, and holds one image per
sensor, so that ``cam_from_world = sensor_from_rig * rig_from_world``.  Without
a rig every camera gets a trivial rig (rig_id = camera_id) and every image a
trivial frame (frame_id = image_id), as COLMAP does for single images.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

# cv2 before pycolmap (project rule: the other order crashed cv2.imwrite)
import cv2  # noqa: F401  # isort: skip
import numpy as np
import pycolmap

from rooftops.core.camera import Camera, Pose

#: largest rotation (rad, Frobenius of R1 - R2) / translation (m) difference accepted
#: between an image's pose and ``sensor_from_rig * rig_from_world``
POSE_TOLERANCE = 1e-6
#: COLMAP camera models read back, and how their parameters map onto Camera fields
CAMERA_MODEL_FIELDS = {
    "SIMPLE_PINHOLE": ("f", "cx", "cy"),
    "PINHOLE": ("fx", "fy", "cx", "cy"),
    "SIMPLE_RADIAL": ("f", "cx", "cy", "k1"),
    "RADIAL": ("f", "cx", "cy", "k1", "k2"),
    "OPENCV": ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"),
}
#: sensor width (mm) given to cameras read back (COLMAP does not store it)
DEFAULT_SENSOR_WIDTH_MM = Camera.__dataclass_fields__["sensor_width_mm"].default

#: an image of the model: (image_id, camera_id, name, cam_from_world pose)
ImageEntry = tuple[int, int, str, Pose]
#: a frame of the rig: (frame_id, {camera_id: image_id}, rig_from_world pose)
FrameEntry = tuple[int, dict[int, int], Pose]


@dataclass(frozen=True)
class RigModel:
    """A camera rig and its frames.

    ``sensor_from_rig``: {camera_id: Pose}; the first entry is the reference
    sensor and must be the identity.  ``frames``: [(frame_id, {camera_id:
    image_id}, rig_from_world Pose)].  ``rig_id`` defaults to the reference
    camera id (trivial rigs of the other cameras take their camera ids).
    """

    sensor_from_rig: dict[int, Pose]
    frames: list[FrameEntry] = field(default_factory=list)
    rig_id: int | None = None

    @property
    def ref_camera_id(self) -> int:
        return next(iter(self.sensor_from_rig))

    @property
    def id(self) -> int:
        return self.ref_camera_id if self.rig_id is None else int(self.rig_id)


class ColmapModel(NamedTuple):
    """What :func:`read_model` returns: {camera_id: Camera}, the images
    [(image_id, camera_id, name, Pose)] sorted by id, and the rig (None when
    every rig is trivial)."""

    cameras: dict[int, Camera]
    images: list[ImageEntry]
    rig: RigModel | None


def _rigid(pose: Pose) -> pycolmap.Rigid3d:
    R = np.asarray(pose.R, dtype=np.float64)
    t = np.asarray(pose.t, dtype=np.float64)
    if R.shape != (3, 3) or t.shape != (3,):
        raise ValueError(f"a Pose needs R (3, 3) and t (3,), got {R.shape} and {t.shape}")
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-9 or np.linalg.det(R) < 0:
        raise ValueError("a Pose's R must be a rotation matrix (orthonormal, det +1)")
    return pycolmap.Rigid3d(pycolmap.Rotation3d(R), t)


def _pose(rigid: pycolmap.Rigid3d) -> Pose:
    return Pose(np.array(rigid.rotation.matrix()), np.array(rigid.translation, dtype=np.float64))


def _compose(a: Pose, b: Pose) -> Pose:
    """The pose a * b (b first): x -> Ra (Rb x + tb) + ta."""
    return Pose(a.R @ b.R, a.R @ b.t + a.t)


def _pose_error(a: Pose, b: Pose) -> float:
    return max(float(np.linalg.norm(a.R - b.R)), float(np.linalg.norm(a.t - b.t)))


def _is_identity(pose: Pose) -> bool:
    return _pose_error(pose, Pose(np.eye(3), np.zeros(3))) <= POSE_TOLERANCE


def _sensor(camera_id: int) -> pycolmap.sensor_t:
    return pycolmap.sensor_t(pycolmap.SensorType.CAMERA, int(camera_id))


def colmap_camera(camera_id: int, camera: Camera) -> pycolmap.Camera:
    """pycolmap camera of a :class:`Camera` (model :attr:`Camera.model`)."""
    return pycolmap.Camera(
        camera_id=int(camera_id),
        model=camera.model,
        width=int(camera.width),
        height=int(camera.height),
        params=[float(p) for p in camera.params],
    )


def camera_from_colmap(camera: pycolmap.Camera, sensor_width_mm: float = DEFAULT_SENSOR_WIDTH_MM) -> Camera:
    """:class:`Camera` of a pycolmap camera of one of :data:`CAMERA_MODEL_FIELDS`."""
    name = camera.model.name
    if name not in CAMERA_MODEL_FIELDS:
        raise ValueError(f"camera {camera.camera_id}: model {name} is not one of {sorted(CAMERA_MODEL_FIELDS)}")
    values = dict(zip(CAMERA_MODEL_FIELDS[name], (float(p) for p in camera.params)))
    if "f" in values:
        values["fx"] = values["fy"] = values.pop("f")
    return Camera(int(camera.width), int(camera.height), sensor_width_mm=sensor_width_mm, **values)


def _as_rig(rig) -> RigModel | None:
    if rig is None or isinstance(rig, RigModel):
        return rig
    if isinstance(rig, tuple) and len(rig) == 2:
        return RigModel(dict(rig[0]), list(rig[1]))
    raise TypeError(f"rig must be a RigModel or a (sensor_from_rig, frames) pair, got {type(rig).__name__}")


def reconstruction(cameras: dict[int, Camera], images: list[ImageEntry], rig=None) -> pycolmap.Reconstruction:
    """A posed :class:`pycolmap.Reconstruction` without 3D points.

    Parameters
    ----------
    cameras
        {camera_id: Camera}.
    images
        [(image_id, camera_id, name, Pose)], the pose world-to-camera
        (``x_cam = R x_world + t``).
    rig
        None, a :class:`RigModel`, or a pair (sensor_from_rig, frames) as in
        :class:`RigModel`.  The images of its frames must have the poses
        ``sensor_from_rig * rig_from_world`` (to :data:`POSE_TOLERANCE`); the
        other images must belong to cameras outside the rig and get trivial
        frames (frame_id = image_id).
    """
    rig = _as_rig(rig)
    rec = pycolmap.Reconstruction()
    by_id: dict[int, ImageEntry] = {}
    for entry in images:
        image_id, camera_id, name, pose = entry
        if int(image_id) in by_id:
            raise ValueError(f"image id {image_id} appears twice")
        if int(camera_id) not in cameras:
            raise ValueError(f"image {image_id} ({name}): unknown camera id {camera_id}")
        by_id[int(image_id)] = (int(image_id), int(camera_id), str(name), pose)
    if len({e[2] for e in by_id.values()}) != len(by_id):
        raise ValueError("image names must be unique")

    rig_cameras = set() if rig is None else {int(c) for c in rig.sensor_from_rig}
    for camera_id, camera in cameras.items():
        cam = colmap_camera(camera_id, camera)
        if int(camera_id) in rig_cameras:
            rec.add_camera(cam)
        else:
            rec.add_camera_with_trivial_rig(cam)

    in_frames: set[int] = set()
    if rig is not None:
        in_frames = _add_rig(rec, rig, by_id)

    for image_id, camera_id, name, pose in by_id.values():
        if image_id in in_frames:
            continue
        if camera_id in rig_cameras:
            raise ValueError(f"image {image_id} ({name}) of rig camera {camera_id} is in no frame")
        if rig is not None and rec.exists_frame(image_id):
            raise ValueError(f"image {image_id} ({name}): its trivial frame id collides with a rig frame")
        rec.add_image_with_trivial_frame(
            pycolmap.Image(name=name, camera_id=camera_id, image_id=image_id), _rigid(pose)
        )
    return rec


def _add_rig(rec: pycolmap.Reconstruction, rig: RigModel, by_id: dict[int, ImageEntry]) -> set[int]:
    """Add the rig, its frames and their images to ``rec``; the ids of those images."""
    if not rig.sensor_from_rig:
        raise ValueError("a rig needs at least one sensor")
    ref = rig.ref_camera_id
    if not _is_identity(rig.sensor_from_rig[ref]):
        raise ValueError(f"the reference sensor (camera {ref}, first of sensor_from_rig) must have the identity pose")
    for camera_id in rig.sensor_from_rig:
        if not rec.exists_camera(int(camera_id)):
            raise ValueError(f"rig sensor: unknown camera id {camera_id}")
    if rec.exists_rig(rig.id):
        raise ValueError(f"rig id {rig.id} collides with the trivial rig of camera {rig.id}")
    crig = pycolmap.Rig(rig_id=rig.id)
    crig.add_ref_sensor(_sensor(ref))
    for camera_id, pose in rig.sensor_from_rig.items():
        if camera_id != ref:
            crig.add_sensor(_sensor(camera_id), _rigid(pose))
    rec.add_rig(crig)

    used: set[int] = set()
    for frame_id, members, rig_from_world in rig.frames:
        frame = pycolmap.Frame(frame_id=int(frame_id), rig_id=rig.id)
        frame.rig_from_world = _rigid(rig_from_world)
        for camera_id, image_id in members.items():
            camera_id, image_id = int(camera_id), int(image_id)
            if camera_id not in rig.sensor_from_rig:
                raise ValueError(f"frame {frame_id}: camera {camera_id} is not a rig sensor")
            if image_id not in by_id:
                raise ValueError(f"frame {frame_id}: unknown image id {image_id}")
            if image_id in used:
                raise ValueError(f"image {image_id} belongs to more than one frame")
            _, image_camera, name, pose = by_id[image_id]
            if image_camera != camera_id:
                raise ValueError(
                    f"frame {frame_id}: image {image_id} ({name}) is of camera {image_camera}, not {camera_id}"
                )
            expected = _compose(rig.sensor_from_rig[camera_id], rig_from_world)
            if _pose_error(pose, expected) > POSE_TOLERANCE:
                raise ValueError(
                    f"frame {frame_id}: the pose of image {image_id} ({name}) is not sensor_from_rig * rig_from_world"
                )
            frame.add_data_id(pycolmap.data_t(_sensor(camera_id), image_id))
            used.add(image_id)
        if rec.exists_frame(int(frame_id)):
            raise ValueError(f"frame id {frame_id} appears twice")
        rec.add_frame(frame)
        for camera_id, image_id in members.items():
            image = pycolmap.Image(name=by_id[int(image_id)][2], camera_id=int(camera_id), image_id=int(image_id))
            image.frame_id = int(frame_id)
            rec.add_image(image)
        rec.register_frame(int(frame_id))
    return used


def write_model(folder, cameras: dict[int, Camera], images: list[ImageEntry], rig=None) -> Path:
    """Write the COLMAP text model of :func:`reconstruction` into ``folder``
    (created if needed): cameras.txt, images.txt, points3D.txt, rigs.txt,
    frames.txt.  Returns the folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    reconstruction(cameras, images, rig).write_text(folder)
    return folder


def read_model(folder, sensor_width_mm: float = DEFAULT_SENSOR_WIDTH_MM) -> ColmapModel:
    """Read a COLMAP model folder (text or binary) with pycolmap.

    Images without a pose are left out.  The rig is the one rig with more
    than one sensor (None when all are trivial; more than one is an error),
    with its registered frames sorted by id.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"no COLMAP model folder {folder}")
    rec = pycolmap.Reconstruction(folder)
    cameras = {int(i): camera_from_colmap(c, sensor_width_mm) for i, c in sorted(rec.cameras.items())}
    images = [
        (int(i), int(im.camera_id), im.name, _pose(im.cam_from_world()))
        for i, im in sorted(rec.images.items())
        if im.has_pose
    ]
    rigs = [r for r in rec.rigs.values() if r.num_sensors() > 1]
    if len(rigs) > 1:
        raise ValueError(f"{folder}: {len(rigs)} multi-sensor rigs; read_model handles one")
    rig = None
    if rigs:
        r = rigs[0]
        sensors = {int(r.ref_sensor_id.id): Pose(np.eye(3), np.zeros(3))}
        for sensor, pose in sorted(r.non_ref_sensors.items(), key=lambda kv: kv[0].id):
            if pose is None:
                raise ValueError(f"{folder}: rig {r.rig_id} sensor {sensor.id} has no sensor_from_rig pose")
            sensors[int(sensor.id)] = _pose(pose)
        frames = [
            (
                int(fid),
                dict(
                    sorted(
                        (int(d.sensor_id.id), int(d.id))
                        for d in f.data_ids
                        if d.sensor_id.type == pycolmap.SensorType.CAMERA
                    )
                ),
                _pose(f.rig_from_world),
            )
            for fid, f in sorted(rec.frames.items())
            if f.rig_id == r.rig_id and f.has_pose()
        ]
        rig = RigModel(sensors, frames, rig_id=int(r.rig_id))
    return ColmapModel(cameras, images, rig)
