"""Parameters of the synthetic datasets (``rooftops synth``): rig, flight, imaging, scene.

The names of presets and archetypes are checked by :mod:`rooftops.synth.presets`
(this package imports nothing from the rest of rooftops).
"""

from __future__ import annotations

from .base import config_class, param, register_section, section


@config_class
class RigConfig:
    width: int = param(1600, min=1, max=16384, unit="px", doc="image width of every camera")
    height: int = param(1200, min=1, max=16384, unit="px", doc="image height of every camera")
    sensor_width_mm: float = param(13.2, min=0, exclusive_min=True, unit="mm",
                                   doc="sensor width of every camera; the focal lengths follow from it")
    nadir_focal_mm: float = param(8.8, min=0, exclusive_min=True, unit="mm", doc="focal length of the nadir camera")
    oblique_focal_mm: float = param(10.5, min=0, exclusive_min=True, unit="mm",
                                    doc="focal length of the four oblique cameras")
    oblique_tilt_deg: float = param(45.0, min=0, max=90, exclusive_max=True, unit="deg",
                                    doc="tilt of the oblique cameras from the nadir (forward, back, left, right)")
    k1: float = param(0.0, min=-1, max=1, doc="OpenCV radial distortion k1 of every camera (0: none)")
    k2: float = param(0.0, min=-1, max=1, doc="OpenCV radial distortion k2 of every camera (0: none)")


@config_class
class FlightConfig:
    gsd: float = param(0.03, min=0, exclusive_min=True, unit="m/px",
                       doc="ground sample distance of the nadir camera on the ground; sets the altitude")
    front_overlap: float = param(0.8, min=0, max=1, exclusive_max=True,
                                 doc="overlap of consecutive nadir images along a line")
    side_overlap: float = param(0.6, min=0, max=1, exclusive_max=True, doc="overlap of neighbouring flight lines")
    margin: float = param(12.0, min=0, unit="m",
                          doc="the flight lines cover the buildings' extent plus this margin, so that the obliques of "
                              "the outer exposures see the facades")
    heading_deg: float = param(0.0, min=-360, max=360, unit="deg",
                               doc="direction of the flight lines, degrees clockwise from north")
    position_noise_m: float = param(0.0, min=0, unit="m", doc="Gaussian noise of the exposure positions")
    attitude_noise_deg: float = param(0.0, min=0, max=90, unit="deg", doc="Gaussian noise of the exposure attitudes")
    images: int = param(0, min=0, max=10_000, unit="images",
                        doc="images wanted (0: as the overlaps give); the spacings scale to come closest (a plan of "
                            "more than 10,000 images is refused)")
    gps: bool = param(True, doc="write the exposure positions as GPS EXIF (false: a flight without GPS; "
                                "dataset.json still records the true positions)")


@config_class
class ImagingConfig:
    samples: int = param(2, min=1, max=16, doc="anti-aliasing: samples x samples rays per pixel")
    sun_azimuth_deg: float = param(150.0, min=-360, max=360, unit="deg", doc="sun direction: azimuth clockwise from north")
    sun_elevation_deg: float = param(50.0, min=0, max=90, unit="deg", doc="sun direction: elevation above the horizon")
    shadows: bool = param(True, doc="cast shadows")
    jpeg_quality: int = param(92, min=1, max=100, doc="JPEG quality of the images")
    depth_views: int = param(3, min=0, doc="depth maps are written for this many views (spread over the flight)")
    exif_orientation: int = param(1, min=1, max=8, choices=(1, 3, 6, 8),
                                  doc="EXIF Orientation tag of the images (6, 8: a camera held portrait, 3: upside "
                                      "down); the pixels are the sensor's, unchanged; 1 writes no tag")


@config_class
class SceneConfig:
    trees: int = param(4, min=0, doc="trees around the buildings")
    cars: int = param(2, min=0, doc="cars around the buildings")
    clutter: bool = param(True, doc="chimneys, tanks and antennas on some roofs")
    max_overhang: float = param(0.6, min=0, unit="m", doc="largest eave / verge overhang drawn")
    spacing: float = param(8.0, min=0, unit="m", doc="gap between neighbouring buildings of a street")
    ground_period_m: float = param(0.0, min=0, unit="m",
                                   doc="the level ground's texture (lawn, road, fields) repeats with this period in x "
                                       "and y, as rows of identical fields or car parks do (a trap for image matching); "
                                       "0: no repetition")
    edge_length: float = param(1.0, min=0, exclusive_min=True, unit="m", doc="edge length of the scene's triangles")
    layout: str = param("street", choices=("street", "village"),
                        doc="street: the buildings in a row, west to east, on level ground with one road along the "
                            "south; village: the archetypes (taken in turn) on plots along roads over a square of "
                            "village_size, with sheds, groups of trees and terrain (rooftops.synth.scene.village_scene)")
    village_size: float = param(350.0, min=50, max=2000, unit="m", doc="village: side of the square the plots lie in")
    village_buildings: int = param(22, min=1, max=200, unit="buildings", doc="village: houses on the plots")
    village_sheds: int = param(5, min=0, max=100, unit="buildings",
                               doc="village: sheds (10-20 m² footprint, gable or flat roof) behind houses")
    village_roads: int = param(2, min=1, max=12, unit="roads",
                               doc="village: roads across the village, alternately east-west and north-south")
    tree_groups: int = param(6, min=0, max=50, unit="groups",
                             doc="village: groups of trees (copses of 8-16 m radius) holding a share "
                                 "tree_groups / (tree_groups + 4) of the trees; the others stand alone")
    slope_deg: float = param(0.0, min=0, max=15, unit="deg",
                             doc="terrain: general slope of the ground (0: level; a street takes this one only)")
    slope_azimuth_deg: float = param(0.0, min=-360, max=360, unit="deg",
                                     doc="terrain: the ground rises towards this direction, clockwise from north")
    embankments: int = param(0, min=0, max=4, unit="banks",
                             doc="terrain (village): parallel embankments across the village, terrace edges between "
                                 "two levels (no plot on them)")
    embankment_height: float = param(3.0, min=0.5, max=10, unit="m", doc="terrain: height of each embankment")
    embankment_width: float = param(4.0, min=0.5, max=50, unit="m",
                                    doc="terrain: horizontal run of each embankment's slope (4 m at 3 m height: 37°)")
    mounds: int = param(0, min=0, max=10, unit="mounds", doc="terrain (village): cosine-shaped mounds (no plot on them)")
    mound_height: float = param(4.0, min=0.5, max=30, unit="m", doc="terrain: height of each mound")
    mound_radius: float = param(15.0, min=2, max=200, unit="m", doc="terrain: radius of each mound's foot")
    terrain_edge: float = param(2.5, min=0.2, max=20, unit="m",
                                doc="terrain: edge length of the ground's triangles where it has embankments or mounds "
                                    "(level or plane ground: 12 m)")
    latitude: float = param(52.0116, min=-90, max=90, unit="deg", doc="geographic origin of the local frame: latitude")
    longitude: float = param(4.3571, min=-180, max=180, unit="deg", doc="geographic origin of the local frame: longitude")
    altitude: float = param(0.0, min=-1000, max=10000, unit="m",
                            doc="geographic origin of the local frame: ellipsoidal height")
    gcps: int = param(0, min=0, max=50, unit="markers",
                      doc="ground control points: checkerboard markers painted on open ground (near the corners "
                          "and the centre of the flown area), with DIR/gcp_list.txt (OpenDroneMap's format); 0: none")
    gcp_size_m: float = param(1.0, min=0.1, max=10, unit="m",
                              doc="side of a marker: a 2 x 2 black-and-white checkerboard whose centre is the point")
    gcp_pixel_noise_px: float = param(0.5, min=0, max=20, unit="px",
                                      doc="Gaussian noise (per axis) of the marker pixel positions in gcp_list.txt")
    gcp_max_views: int = param(6, min=1, max=100, unit="images",
                               doc="observations per marker in gcp_list.txt at most (nadir views first)")


@config_class
class SynthConfig:
    seed: int = param(0, min=0, doc="random seed (building parameters, clutter, textures)")
    scene: SceneConfig = section(SceneConfig, doc="the scene around the buildings")
    rig: RigConfig = section(RigConfig, doc="the camera rig (one nadir, four obliques)")
    flight: FlightConfig = section(FlightConfig, doc="the flight plan")
    imaging: ImagingConfig = section(ImagingConfig, doc="rendering")


register_section("synth", SynthConfig)
