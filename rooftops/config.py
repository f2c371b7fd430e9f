"""Typed parameter objects, one per stage, with documented defaults.

Every number the segmentation uses lives here.  Lengths that depend on the
mesh resolution are given as *factors of the median edge length* so that one
configuration works for meshes of every density; the resolved absolute values
are reported in ``segments.json``.

The workflow's ``config/schema.yaml`` mirrors these classes (its ``segment``
section is checked against :func:`json_schema` by the tests).
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field, fields
from pathlib import Path

import yaml


class ConfigError(ValueError):
    """A configuration file or override is invalid."""


@dataclass(frozen=True)
class IntakeConfig:
    #: vertices closer than this factor times the median edge length are merged
    merge_tolerance: float = 1e-6
    #: faces whose area is below this factor times the median face area are dropped
    min_face_area: float = 1e-10


@dataclass(frozen=True)
class DenoiseConfig:
    #: "auto": filter only meshes whose median dihedral angle exceeds
    #: ``auto_threshold_deg`` (noisy photogrammetric meshes); "on" / "off" force it.
    mode: str = "auto"
    auto_threshold_deg: float = 6.0
    #: radius of the plane patches of the robust normals, x median edge length
    patch_radius_factor: float = 4.0
    #: bilateral normal filtering iterations after the patch normals
    normal_iterations: int = 5
    #: spatial Gaussian width, as a factor of the median edge length
    sigma_spatial: float = 2.0
    #: range Gaussian width on normal differences (|n_i - n_j|, 0..2)
    sigma_normal: float = 0.2


@dataclass(frozen=True)
class SharpConfig:
    #: an edge is sharp when the angle between its two face normals exceeds this
    angle_deg: float = 25.0
    #: subdivide triangles whose three vertices are all sharp (ALGORITHM.md §1)
    enrich: bool = True


@dataclass(frozen=True)
class CurvatureConfig:
    #: "geodesic" (faces reached within ``radius``) or "ring" (n-ring)
    neighbourhood: str = "geodesic"
    #: geodesic radius as a factor of the median edge length
    radius_factor: float = 2.5
    #: n for the ring neighbourhood
    rings: int = 2
    #: include sharp edges in the tensor of the vertex classification.  Off by
    #: default: sharp edges bound regions by themselves, and leaving them out
    #: keeps planes next to a crease at curvature 0 instead of a band of
    #: "bent" vertices along every ridge.  The boundary curvature c_ij used in
    #: merging always includes them.
    include_sharp_edges: bool = False


@dataclass(frozen=True)
class ClassifyConfig:
    #: K of the K-means on (|K_min|, |K_max|)
    clusters: int = 5
    #: cluster regularisation: centres closer than this (in curvature x radius,
    #: dimensionless) are merged
    merge_tolerance: float = 0.04
    #: K-means restarts (k-means++ seeding makes one enough on 2-D features)
    n_init: int = 1
    max_iter: int = 100


@dataclass(frozen=True)
class GrowConfig:
    #: a triangle joins a region only if its normal is within this angle of the
    #: seed triangle's normal (0 = the thesis's rule alone; see README)
    max_normal_angle_deg: float = 15.0
    #: how unlabelled leftovers are assigned: to the neighbour region whose
    #: normal agrees best (they join across non-sharp edges first)
    leftover_max_iterations: int = 1000


@dataclass(frozen=True)
class MergeConfig:
    #: stop when the smallest D_ij exceeds this (dimensionless, see README)
    threshold: float = 0.25
    #: or when this many regions remain (0 = no target)
    target_regions: int = 0
    #: S_ij reference area, as a fraction of the total mesh area
    small_area_fraction: float = 0.01
    #: planarity guard: refuse merges of two regions whose plane normals
    #: differ by more than ``guard_angle_deg``, or whose merged plane's RMS
    #: distance exceeds sqrt((guard_rms_factor x median edge)^2 +
    #: (guard_rms_ratio x the two regions' own area-weighted RMS)^2) — the
    #: second term lets noisy meshes merge pieces of one plane
    guard: bool = True
    guard_angle_deg: float = 12.0
    guard_rms_factor: float = 0.35
    guard_rms_ratio: float = 1.5
    #: regions smaller than this many faces skip the guard's angle and RMS
    #: tests (too small for a trustworthy plane) but must lie on the plane
    #: of the region they join
    guard_min_faces: int = 30
    #: regions with fewer faces than this are merged into their best
    #: neighbour after the main merging, whatever their distance
    min_region_faces: int = 30
    #: regions whose mean width (2 x area / perimeter) is below this factor x
    #: median edge length are slivers along creases and are merged the same way
    min_width_factor: float = 2.0
    #: boundary rectification passes: boundary faces move to the adjacent
    #: planar region whose plane fits them better (0 disables)
    rectify_iterations: int = 24
    #: a region is planar for rectification when this share of its area has
    #: normals within ``guard_angle_deg`` of its plane
    planar_fraction: float = 0.8
    #: rectification cost of keeping a face in a non-planar region
    outlier_cost: float = 9.0
    #: rectification cost per neighbour with another label
    smoothness: float = 1.0
    #: floor of the rectification's distance unit, x median edge length
    rectify_sigma_factor: float = 0.1
    #: weight of normal disagreement against distance in rectification
    rectify_normal_weight: float = 0.02


@dataclass(frozen=True)
class RoofConfig:
    #: segments whose normal is within this of vertical (and that face up) are roof candidates
    max_tilt_deg: float = 80.0
    #: minimum roof-plane area as a fraction of the largest candidate's area
    min_area_fraction: float = 0.005
    #: and at least this factor times the squared median edge length (about
    #: 2.3 triangles of median size per unit: 20 is about 46 triangles)
    min_area_edge_factor: float = 20.0
    #: ground: near-horizontal segments whose mean height is within this of
    #: the mesh's lowest point, as a fraction of the mesh height
    ground_height_fraction: float = 0.05
    #: ground segments are at most this far from horizontal
    ground_max_tilt_deg: float = 10.0
    #: roof planes are at least this wide on average (2 x area / perimeter, in
    #: mesh units: metres), which keeps parapet caps and wall tops out
    min_width: float = 0.5
    #: and their (filtered) face normals agree: the arccos of the length of the
    #: area-weighted mean normal is at most this (0 on a plane, 45 for two
    #: perpendicular walls; noisy synthetic roofs reach about 20)
    max_normal_spread_deg: float = 30.0
    #: and their mean height is at least this above the ground (mesh units: metres;
    #: the roofs of cars in a reconstructed scene stay below it)
    min_height_above_ground: float = 2.0
    #: a roof candidate smaller than this fraction of the largest one must share
    #: at least ``min_carrier_contact`` of its border with walls or other roof
    #: candidates (the planar bits of a tree crown are bordered by the crown)
    isolated_max_area_fraction: float = 0.1
    min_carrier_contact: float = 0.25
    #: adjacent roof segments are one plane when their normals differ by at most this
    join_angle_deg: float = 4.0
    #: ... and the joined plane's RMS distance is at most this factor x median edge length
    join_rms_factor: float = 0.5
    #: roof objects (chimneys, tanks, antennas): raised parts bounded only by roof
    #: planes whose total area is at most this fraction of the roof area
    object_max_area_fraction: float = 0.1
    #: roof-plane outlines are simplified (Douglas-Peucker) with this factor x median edge length
    outline_tolerance_factor: float = 1.5
    #: planes within this of horizontal count as flat (slope 0) for the roof type
    flat_slope_deg: float = 5.0
    #: aspects / slopes within this count as the same direction / pitch for the roof type
    type_angle_tolerance_deg: float = 15.0
    #: clockwise angle from the +y axis of the input to north (0: +y is north)
    north_deg: float = 0.0


@dataclass(frozen=True)
class RenderConfig:
    #: write segments.png and roofs.png
    enabled: bool = True
    width: int = 1200
    height: int = 900
    #: viewing direction: azimuth clockwise from north, elevation above the horizon
    azimuth_deg: float = 210.0
    elevation_deg: float = 35.0
    #: vertical field of view of the pinhole camera
    fov_deg: float = 30.0


@dataclass(frozen=True)
class EvaluateConfig:
    #: a true and a predicted plane match when their overlap is at least this
    #: share of the area of each (ISPRS benchmark: 0.5)
    overlap: float = 0.5
    #: overlaps of at least this share of either plane's area relate two planes
    #: (for the 1:M, N:1, N:M counts)
    relation: float = 0.1
    #: planes above this area (m^2) are also scored separately
    large_plane_area: float = 10.0
    #: labels of a different mesh transfer to faces at most this far (mesh
    #: units) from it; farther faces count as not roof
    transfer_max_distance: float = 0.5
    #: name of the integer face property of a labelled PLY
    label_property: str = "gt_plane"

    def __post_init__(self):
        _check(self)


@dataclass(frozen=True)
class TileConfig:
    #: split the mesh into per-building tiles (false: one tile holding every face)
    enabled: bool = True
    #: edge of the raster cells of the ground model and the footprints (m); it
    #: grows by itself where the mesh would need more than 25 million cells
    cell_size: float = 0.5
    #: the ground is a grey opening of the lowest heights with a window this
    #: wide (m): it must be wider than the widest building (courtyards aside)
    ground_window: float = 60.0
    #: faces whose centroid is at least this high above the ground are raised (m;
    #: cars and garden walls stay below it)
    min_height: float = 2.0
    #: raised parts closer than this are one component (m)
    gap: float = 1.0
    #: components whose footprint covers at least this are buildings (m²); the
    #: raised faces of smaller ones (trees, cars, sheds) are in no tile
    min_footprint_area: float = 30.0
    #: and, when this is above 0, walls: steep faces (over 60° from horizontal)
    #: on or beside the footprint of at least this area per metre of its raster
    #: outline (m).  Off by default: reconstructed houses have 0-1.8 (the tiny
    #: preset's walls are trimmed away entirely), the raised terrain of the
    #: Brighton park 0.07-0.1; 0.2 keeps such terrain out where walls are seen
    min_wall_height: float = 0.0
    #: every face within this of a building's footprint joins the tile of the
    #: nearest building (m): a ring of ground for the segmentation to find the ground
    margin: float = 4.0
    #: write tiles.png, the mesh coloured by tile
    render: bool = True

    def __post_init__(self):
        _check(self)
        for name in ("cell_size", "ground_window"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"TileConfig.{name}: {getattr(self, name)!r} must be positive")


@dataclass(frozen=True)
class SegmentConfig:
    seed: int = 0
    up: str = "z"
    intake: IntakeConfig = field(default_factory=IntakeConfig)
    denoise: DenoiseConfig = field(default_factory=DenoiseConfig)
    sharp: SharpConfig = field(default_factory=SharpConfig)
    curvature: CurvatureConfig = field(default_factory=CurvatureConfig)
    classify: ClassifyConfig = field(default_factory=ClassifyConfig)
    grow: GrowConfig = field(default_factory=GrowConfig)
    merge: MergeConfig = field(default_factory=MergeConfig)
    roof: RoofConfig = field(default_factory=RoofConfig)
    render: RenderConfig = field(default_factory=RenderConfig)

    def __post_init__(self):
        _check(self)


# --- synthetic datasets (rooftops synth) ------------------------------------------------


@dataclass(frozen=True)
class RigConfig:
    #: image size of every camera (px)
    width: int = 1600
    height: int = 1200
    #: sensor width (mm) of every camera; the focal lengths follow from it
    sensor_width_mm: float = 13.2
    #: focal length of the nadir camera (mm)
    nadir_focal_mm: float = 8.8
    #: focal length of the four oblique cameras (mm)
    oblique_focal_mm: float = 10.5
    #: tilt of the oblique cameras from the nadir (forward, back, left, right)
    oblique_tilt_deg: float = 45.0
    #: OpenCV radial distortion of every camera (0: none)
    k1: float = 0.0
    k2: float = 0.0


@dataclass(frozen=True)
class FlightConfig:
    #: ground sample distance of the nadir camera on the ground (m/px); sets the altitude
    gsd: float = 0.03
    #: overlap of consecutive nadir images along a line, and of neighbouring lines
    front_overlap: float = 0.8
    side_overlap: float = 0.6
    #: the flight lines cover the buildings' extent plus this margin (m), so
    #: that the obliques of the outer exposures see the facades
    margin: float = 12.0
    #: direction of the flight lines, degrees clockwise from north
    heading_deg: float = 0.0
    #: Gaussian noise of the exposure positions (m) and attitudes (degrees)
    position_noise_m: float = 0.0
    attitude_noise_deg: float = 0.0
    #: images wanted (0: as the overlaps give); the spacings scale to come closest
    images: int = 0


@dataclass(frozen=True)
class ImagingConfig:
    #: anti-aliasing: samples x samples rays per pixel
    samples: int = 2
    #: sun direction: azimuth clockwise from north, elevation above the horizon
    sun_azimuth_deg: float = 150.0
    sun_elevation_deg: float = 50.0
    shadows: bool = True
    jpeg_quality: int = 92
    #: depth maps are written for this many views (spread over the flight)
    depth_views: int = 3


@dataclass(frozen=True)
class SceneConfig:
    #: trees and cars around the buildings
    trees: int = 4
    cars: int = 2
    #: chimneys, tanks and antennas on some roofs
    clutter: bool = True
    #: largest eave / verge overhang drawn (m)
    max_overhang: float = 0.6
    #: gap between neighbouring buildings of a street (m)
    spacing: float = 8.0
    #: edge length of the scene's triangles (m)
    edge_length: float = 1.0
    #: geographic origin of the local frame: latitude, longitude (degrees), ellipsoidal height (m)
    latitude: float = 52.0116
    longitude: float = 4.3571
    altitude: float = 0.0


@dataclass(frozen=True)
class SynthConfig:
    seed: int = 0
    scene: SceneConfig = field(default_factory=SceneConfig)
    rig: RigConfig = field(default_factory=RigConfig)
    flight: FlightConfig = field(default_factory=FlightConfig)
    imaging: ImagingConfig = field(default_factory=ImagingConfig)

    def __post_init__(self):
        _check(self)


# --- photogrammetry (rooftops reconstruct) ----------------------------------------------


@dataclass(frozen=True)
class ImagesConfig:
    #: images smaller than this (either side, px) are refused
    min_size: int = 200
    #: extensions read (case-insensitive), comma-separated
    extensions: str = ".jpg,.jpeg,.png,.tif,.tiff"
    #: COLMAP rig-config JSON of the camera rig (image_prefix, ref_sensor, cam_from_rig_*; `--rig`);
    #: null: the rig of the synthetic dataset the images belong to, if any
    rig: str | None = None
    #: without a rig file: the camera folders are one rig with unknown sensor poses (estimated after mapping)
    folder_rig: bool = False


@dataclass(frozen=True)
class FeaturesConfig:
    #: SIFT runs on images downscaled to at most this size (px, longest side)
    max_image_size: int = 1600
    max_num_features: int = 4096
    #: threads for extraction and matching (0: all cores)
    num_threads: int = 0


@dataclass(frozen=True)
class MatchingConfig:
    #: "auto": spatial with GPS priors, else exhaustive up to ``exhaustive_max_images``, else sequential
    mode: str = "auto"
    #: spatial matching: this many nearest neighbours by GPS, within this distance (m)
    spatial_max_neighbors: int = 20
    spatial_max_distance: float = 100.0
    #: sequential matching overlap (images)
    sequential_overlap: int = 10
    exhaustive_max_images: int = 60


@dataclass(frozen=True)
class MappingConfig:
    #: "incremental" or "global"
    mapper: str = "incremental"
    #: fewer registered images than this share stops the run (the report names the others)
    min_registered_fraction: float = 0.5
    #: use the rig of the images stage (one pose per exposure, the cameras rigid in it)
    use_rig: bool = True
    #: bundle adjustment refines the given sensor poses of the rig (false: kept as given)
    refine_rig: bool = False


@dataclass(frozen=True)
class DenseConfig:
    #: images are undistorted and downscaled to at most this size (px) for stereo
    max_image_size: int = 800
    #: source views per reference image
    num_sources: int = 4
    #: SGBM block size (odd) and disparity search range (px, a multiple of 16)
    block_size: int = 3
    num_disparities: int = 128
    #: a depth survives when at least this many other views agree within ``consistency`` (relative)
    min_consistent_views: int = 1
    consistency: float = 0.01
    #: use COLMAP PatchMatch where pycolmap has CUDA
    use_patch_match: bool = True


@dataclass(frozen=True)
class MeshConfig:
    #: point-cloud voxel size before meshing (m)
    voxel_size: float = 0.05
    #: screened Poisson octree depth
    poisson_depth: int = 9
    #: vertices of the lowest-density quantile are trimmed
    density_quantile: float = 0.05
    #: crop to the sparse points' extent plus this margin (m); 0 disables
    crop_margin: float = 5.0
    #: holes the trimming cuts into the surface (no depth there: shadowed or
    #: grazing parts) up to this area (m²) keep the Poisson surface; 0 disables
    max_hole_area: float = 4.0
    #: decimate to at most this many faces (0: no decimation)
    target_faces: int = 200000


@dataclass(frozen=True)
class ReconstructConfig:
    seed: int = 0
    images: ImagesConfig = field(default_factory=ImagesConfig)
    features: FeaturesConfig = field(default_factory=FeaturesConfig)
    matching: MatchingConfig = field(default_factory=MatchingConfig)
    mapping: MappingConfig = field(default_factory=MappingConfig)
    dense: DenseConfig = field(default_factory=DenseConfig)
    mesh: MeshConfig = field(default_factory=MeshConfig)

    def __post_init__(self):
        _check(self)


_CHOICES = {
    ("SegmentConfig", "up"): ("z", "y"),
    ("DenoiseConfig", "mode"): ("auto", "on", "off"),
    ("CurvatureConfig", "neighbourhood"): ("geodesic", "ring"),
    ("MatchingConfig", "mode"): ("auto", "spatial", "sequential", "exhaustive"),
    ("MappingConfig", "mapper"): ("incremental", "global"),
}
#: numbers that may be negative (all others must be >= 0)
_SIGNED = {"latitude", "longitude", "altitude", "k1", "k2", "heading_deg", "north_deg", "azimuth_deg", "elevation_deg"}
_POSITIVE = {
    "radius_factor", "rings", "clusters", "n_init", "max_iter", "sigma_spatial", "sigma_normal", "width", "height",
    "fov_deg", "overlap", "sensor_width_mm", "nadir_focal_mm", "oblique_focal_mm", "gsd", "samples", "edge_length",
    "jpeg_quality", "min_size", "max_image_size", "max_num_features", "num_sources", "block_size", "num_disparities",
    "voxel_size", "poisson_depth",
}


def _check(cfg) -> None:
    for f in fields(cfg):
        value = getattr(cfg, f.name)
        if dataclasses.is_dataclass(value):
            _check(value)
            continue
        choices = _CHOICES.get((type(cfg).__name__, f.name))
        if choices and value not in choices:
            raise ConfigError(f"{type(cfg).__name__}.{f.name}: {value!r} is not one of {choices}")
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if (value < 0 and f.name not in _SIGNED) or (f.name in _POSITIVE and value <= 0):
                raise ConfigError(f"{type(cfg).__name__}.{f.name}: {value!r} must be positive")


def _field_types(cls) -> dict:
    return typing.get_type_hints(cls)


def _coerce(cls, name: str, value, where: str):
    kind = _field_types(cls)[name]
    if value is None and type(None) in typing.get_args(kind):
        return None
    if dataclasses.is_dataclass(kind):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping")
        return from_dict(kind, value, where)
    if kind is bool:
        if isinstance(value, str) and value.lower() in ("true", "false", "yes", "no", "on", "off", "1", "0"):
            return value.lower() in ("true", "yes", "on", "1")
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if kind is int:
        try:
            if isinstance(value, bool) or float(value) != int(float(value)):
                raise ValueError
            return int(float(value))
        except (TypeError, ValueError):
            raise ConfigError(f"{where}: expected an integer, got {value!r}") from None
    if kind is float:
        try:
            if isinstance(value, bool):
                raise ValueError
            return float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{where}: expected a number, got {value!r}") from None
    return str(value)


def from_dict(cls, data: dict, where: str = ""):
    """Build ``cls`` from a (possibly partial) nested mapping; unknown keys are errors."""
    names = {f.name for f in fields(cls)}
    kwargs = {}
    for key, value in (data or {}).items():
        path = f"{where}.{key}" if where else key
        if key not in names:
            raise ConfigError(f"unknown configuration key {path!r} (known: {', '.join(sorted(names))})")
        kwargs[key] = _coerce(cls, key, value, path)
    return cls(**kwargs)


def to_dict(cfg) -> dict:
    return dataclasses.asdict(cfg)


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """Apply ``key.sub=value`` strings (values parsed as YAML scalars) to a nested dict."""
    data = dict(data)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected key=value")
        key, raw = item.split("=", 1)
        parts = key.strip().split(".")
        node = data
        for part in parts[:-1]:
            node[part] = dict(node.get(part) or {})
            node = node[part]
        node[parts[-1]] = yaml.safe_load(raw)
    return data


def load_config(path: str | Path | None = None, overrides: list[str] | None = None, *, cls=None, section: str = "segment", **top):
    """Read a YAML file (optional), apply ``--set`` overrides and top-level values.

    Returns a ``cls`` (default :class:`SegmentConfig`); a workflow
    ``config.yaml`` keeps each class under its ``section`` key.
    """
    cls = cls or SegmentConfig
    data: dict = {}
    if path is not None:
        path = Path(path)
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except FileNotFoundError:
            raise ConfigError(f"{path}: configuration file not found") from None
        except yaml.YAMLError as exc:
            raise ConfigError(f"{path}: not valid YAML ({exc})") from None
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: expected a mapping at the top level")
        if section in data and isinstance(data[section], dict):
            data = data[section]
        elif any(k in data for k in ("synthetic", "segment", "evaluate", "reconstruct")):
            data = {}  # a workflow config without this section
    data = apply_overrides(data, overrides or [])
    for key, value in top.items():
        if value is not None:
            data[key] = value
    return from_dict(cls, data)


def json_schema(cls=SegmentConfig) -> dict:
    """JSON Schema of a config class (the workflow schema mirrors it)."""
    props = {}
    for f in fields(cls):
        kind = _field_types(cls)[f.name]
        if dataclasses.is_dataclass(kind):
            props[f.name] = json_schema(kind)
            continue
        optional = type(None) in typing.get_args(kind)
        if optional:
            kind = next(k for k in typing.get_args(kind) if k is not type(None))
        entry = {bool: {"type": "boolean"}, int: {"type": "integer"}, float: {"type": "number"}}.get(
            kind, {"type": "string"}
        )
        entry = dict(entry)
        if optional:
            entry["type"] = [entry["type"], "null"]
        choices = _CHOICES.get((cls.__name__, f.name))
        if choices:
            entry["enum"] = list(choices)
        entry["default"] = f.default
        props[f.name] = entry
    return {"type": "object", "additionalProperties": False, "properties": props}


# --- the workflow's config files, generated from the classes above --------------------

_WORKFLOW_HEAD = """\
# rooftops workflow configuration, checked at start-up by workflow/schemas/config.schema.yaml.
# Generated from rooftops/config.py (python -m rooftops.config); copy it and pass
# --configfile to change it.  Results: results/<dataset>/, results/summary/accuracy.{md,html}.

# Synthetic UAV datasets (presets of synthetic/presets, or archetypes) rendered into
# resources/datasets/<preset>/ and run through the whole workflow: images -> cameras ->
# mesh -> per-building tiles -> roof planes -> scores against their exact ground truth.
synthetic:
  presets: [gable, mansard, flat, dormer]
  images: 30      # images per dataset (null: as many as the preset's flight plan needs)
  size: 800x600   # image size, WxH (null: the preset's own, 1600x1200 by default)
  gsd: 0.07       # nadir ground sample distance, m (null: the preset's own); sets the flying height (37 m at 800x600)
  seed: 0

# Synthetic building meshes without images (exact labels), segmented directly.
buildings:
  archetypes: []  # any of: flat gable hip mansard cross_gable dormer chimney complex
  faces: 50000    # approximate triangles per building
  seed: 0
  noise: 0.0      # Gaussian vertex noise, fraction of the building size

# Your own image folders, one dataset each (named after the folder), e.g. [flights/north, flights/south].
image_folders: []

# Or a sample sheet (tab-separated, header row, one dataset per row;
# checked by workflow/schemas/samples.schema.yaml):
#   name           the dataset's name (results/<name>/)
#   images         a folder of images (nadir + obliques, GPS EXIF used)  } exactly one
#   mesh           a ready mesh (PLY/OBJ/OFF/STL/glTF): no reconstruction } of the two
#   rig            optional: COLMAP rig configuration (JSON) of the images
#   manual_planes  optional: manually counted roof planes (the count table)
#   labels         optional: ground truth, a PLY with an integer face property
#                  (evaluate.label_property) in the frame of the mesh / reconstruction
# Relative paths are relative to the working directory.  Example: config/datasets.example.tsv
samples: null
"""

def _field_comments() -> dict:
    """The ``#:`` comments above each field in this file, by (class, field)."""
    import re

    comments, cls, buf = {}, None, []
    for line in Path(__file__).read_text().splitlines():
        m = re.match(r"class (\w+)", line)
        if m:
            cls, buf = m.group(1), []
            continue
        m = re.match(r"\s+#: ?(.*)", line)
        if m:
            buf.append(m.group(1))
            continue
        m = re.match(r"\s+(\w+): [\w\[\]| ]+ = ", line)
        if m and cls:
            comments[(cls, m.group(1))] = " ".join(buf)
        buf = []
    return comments


def workflow_config_yaml() -> str:
    """``config/config.yaml``: the workflow's keys and every segmentation default, commented."""
    comments = _field_comments()
    out = [_WORKFLOW_HEAD.rstrip("\n")]

    def emit(obj, indent):
        for f in fields(obj):
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                out.append(" " * indent + f"{f.name}:")
                emit(value, indent + 2)
                continue
            text = yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()
            if isinstance(value, float) and "e" in text and "." not in text:
                text = text.replace("e", ".0e")  # YAML 1.1 needs the dot
            note = comments.get((type(obj).__name__, f.name))
            out.append(" " * indent + f"{f.name}: {text}" + (f"  # {note}" if note else ""))

    for section, cls, note in _WORKFLOW_SECTIONS:
        out += ["", f"# {note}", f"{section}:"]
        emit(cls(), 2)
    return "\n".join(out) + "\n"


def workflow_schema() -> dict:
    """JSON Schema of the workflow's ``config/config.yaml``."""
    from .synth.buildings import ARCHETYPES
    from .synth.presets import preset_names

    scenes = sorted(set(preset_names()) | set(ARCHETYPES))
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "description": "rooftops workflow configuration",
        "type": "object",
        "additionalProperties": False,
        "required": ["synthetic", "buildings", "image_folders", "samples"] + [s for s, *_ in _WORKFLOW_SECTIONS],
        "properties": {
            "synthetic": {
                "type": "object",
                "additionalProperties": False,
                "required": ["presets", "images", "size", "gsd", "seed"],
                "properties": {
                    "presets": {"type": "array", "items": {"enum": scenes}, "uniqueItems": True},
                    "images": {"type": ["integer", "null"], "minimum": 1},
                    "size": {"type": ["string", "null"], "pattern": "^[0-9]+x[0-9]+$"},
                    "gsd": {"type": ["number", "null"], "exclusiveMinimum": 0},
                    "seed": {"type": "integer", "minimum": 0},
                },
            },
            "buildings": {
                "type": "object",
                "additionalProperties": False,
                "required": ["archetypes", "faces", "seed", "noise"],
                "properties": {
                    "archetypes": {"type": "array", "items": {"enum": list(ARCHETYPES)}, "uniqueItems": True},
                    "faces": {"type": "integer", "minimum": 100},
                    "seed": {"type": "integer", "minimum": 0},
                    "noise": {"type": "number", "minimum": 0},
                },
            },
            "image_folders": {"type": "array", "items": {"type": "string"}, "uniqueItems": True},
            "samples": {"type": ["string", "null"]},
            **{section: json_schema(cls) for section, cls, _ in _WORKFLOW_SECTIONS},
        },
    }


#: the package's sections of the workflow config: (key, class, comment)
_WORKFLOW_SECTIONS = (
    ("reconstruct", ReconstructConfig, "Photogrammetry (`rooftops reconstruct`, rooftops.config.ReconstructConfig)."),
    ("tiles", TileConfig, "Per-building tiles of a mesh (`rooftops tiles`, rooftops.config.TileConfig): each tile is segmented as its own job."),
    ("segment", SegmentConfig, "Segmentation (`rooftops segment`, rooftops.config.SegmentConfig; lengths are factors of the median edge length)."),
    ("evaluate", EvaluateConfig, "Thresholds of `rooftops evaluate` (rooftops.config.EvaluateConfig)."),
)
WORKFLOW_CONFIG = Path(__file__).resolve().parents[1] / "config" / "config.yaml"
WORKFLOW_SCHEMA = Path(__file__).resolve().parents[1] / "workflow" / "schemas" / "config.schema.yaml"


if __name__ == "__main__":  # regenerate the workflow's config files
    WORKFLOW_CONFIG.write_text(workflow_config_yaml())
    header = "# JSON Schema of config/config.yaml (generated: python -m rooftops.config).\n"
    WORKFLOW_SCHEMA.parent.mkdir(parents=True, exist_ok=True)
    WORKFLOW_SCHEMA.write_text(header + yaml.safe_dump(workflow_schema(), sort_keys=False))
    print(f"wrote {WORKFLOW_CONFIG} and {WORKFLOW_SCHEMA}")
