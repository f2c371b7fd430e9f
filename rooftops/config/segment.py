"""Parameters of the segmentation (``rooftops segment``), one class per stage.

Every number the segmentation uses lives here.  Lengths that depend on the
mesh resolution are given as *factors of the median edge length* so that one
configuration works for meshes of every density; the resolved absolute values
are reported in ``segments.json``.
"""

from __future__ import annotations

from .base import config_class, param, register_section, section
from .render import RenderConfig

EDGE = "x median edge length"


@config_class
class IntakeConfig:
    merge_tolerance: float = param(1e-6, min=0, max=1, unit=EDGE,
                                   doc="vertices closer than this factor times the median edge length are merged")
    min_face_area: float = param(1e-10, min=0, max=1, unit="x median face area",
                                 doc="faces whose area is below this factor times the median face area are dropped")


@config_class
class DenoiseConfig:
    mode: str = param("auto", choices=("auto", "on", "off"),
                      doc='"auto": filter only meshes whose median dihedral angle exceeds ``auto_threshold_deg`` '
                          '(noisy photogrammetric meshes); "on" / "off" force it.')
    auto_threshold_deg: float = param(6.0, min=0, max=180, unit="deg",
                                      doc='median dihedral angle above which "auto" filters the normals')
    normal_error_deg: float = param(1.5, min=0, max=45, exclusive_min=True, unit="deg",
                                    doc="the plane patches of the robust normals are as wide as a plane fit needs to "
                                        "have this normal error at the mesh's measured vertex noise and density "
                                        "(radius sqrt(2 sigma / (error sqrt(pi rho))), sigma the noise, rho vertices per m²)")
    min_patch_radius_factor: float = param(1.5, min=0, exclusive_min=True, unit=EDGE,
                                           doc="the patch radius is at least this, x median edge length")
    max_patch_radius_factor: float = param(4.0, min=0, exclusive_min=True, unit=EDGE,
                                           doc="the patch radius is at most this, x median edge length (a ceiling on the "
                                               "cost on very noisy meshes)")
    patch_spacing_factor: float = param(0.5, min=0, max=1,
                                        doc="the plane patches are centred on one vertex per cell of a grid of this "
                                            "x the patch radius (0: a patch per vertex, the cost growing with the "
                                            "patch's area on noisy meshes)")
    normal_iterations: int = param(5, min=0, doc="bilateral normal filtering iterations after the patch normals")
    sigma_spatial: float = param(2.0, min=0, exclusive_min=True, unit=EDGE,
                                 doc="spatial Gaussian width, as a factor of the median edge length")
    sigma_normal: float = param(0.2, min=0, exclusive_min=True,
                                doc="range Gaussian width on normal differences (|n_i - n_j|, 0..2)")
    propagation_passes: int = param(3, min=0,
                                    doc="passes in which a face that lies off its patch's plane and whose own normal "
                                        "contradicts it takes a neighbour face's better-fitting patch (0: none)")
    propagation_sigmas: float = param(3.0, min=0, exclusive_min=True,
                                      doc="a face's own normal contradicts its patch beyond this many of its normal "
                                          "errors (sigma sqrt(sum |e|²) / 2A at the measured vertex noise sigma, at "
                                          "least the median face's)")


@config_class
class SharpConfig:
    angle_deg: float = param(25.0, min=0, max=180, unit="deg",
                             doc="an edge is sharp when the angle between its two face normals exceeds this")
    enrich: bool = param(True, doc="subdivide triangles whose three vertices are all sharp (ALGORITHM.md §1)")


@config_class
class CurvatureConfig:
    neighbourhood: str = param("geodesic", choices=("geodesic", "ring"),
                               doc='"geodesic" (faces reached within ``radius``) or "ring" (n-ring)')
    radius_factor: float = param(2.5, min=0, exclusive_min=True, unit=EDGE,
                                 doc="geodesic radius as a factor of the median edge length")
    rings: int = param(2, min=1, doc="n for the ring neighbourhood")
    include_sharp_edges: bool = param(
        False,
        doc="include sharp edges in the tensor of the vertex classification.  Off by default: sharp edges bound "
            "regions by themselves, and leaving them out keeps planes next to a crease at curvature 0 instead of a "
            'band of "bent" vertices along every ridge.  The boundary curvature c_ij used in merging always '
            "includes them.")


@config_class
class ClassifyConfig:
    clusters: int = param(5, min=1, doc="K of the K-means on (|K_min|, |K_max|)")
    merge_tolerance: float = param(0.04, min=0,
                                   doc="cluster regularisation: centres closer than this (in curvature x radius, "
                                       "dimensionless) are merged")
    n_init: int = param(1, min=1, doc="K-means restarts (k-means++ seeding makes one enough on 2-D features)")
    max_iter: int = param(100, min=1, doc="K-means iterations at most")


@config_class
class GrowConfig:
    max_normal_angle_deg: float = param(15.0, min=0, max=180, unit="deg",
                                        doc="a triangle joins a region only if its normal is within this angle of "
                                            "the seed triangle's normal (0 = the thesis's rule alone; see README)")
    leftover_max_iterations: int = param(1000, min=0,
                                         doc="how unlabelled leftovers are assigned: to the neighbour region whose "
                                             "normal agrees best (they join across non-sharp edges first); at most "
                                             "this many passes")


@config_class
class MergeConfig:
    threshold: float = param(0.25, min=0, doc="stop when the smallest D_ij exceeds this (dimensionless, see README)")
    target_regions: int = param(0, min=0, doc="or when this many regions remain (0 = no target)")
    small_area: float = param(10.0, min=0, unit="m²",
                              doc="S_ij reference area (mesh units squared): merges that absorb a region smaller "
                                  "than this are cheaper (the thesis used 1 % of the mesh area, which made the "
                                  "result depend on how much ground and how many neighbours a tile holds)")
    guard: bool = param(True,
                        doc="planarity guard: refuse merges of two regions whose plane normals differ by more than "
                            "``guard_angle_deg``, or whose merged plane's RMS distance exceeds "
                            "sqrt((guard_rms_factor x median edge)^2 + (guard_rms_ratio x the two regions' own "
                            "area-weighted RMS)^2) — the second term lets noisy meshes merge pieces of one plane")
    guard_angle_deg: float = param(12.0, min=0, max=180, unit="deg",
                                   doc="planarity guard: largest angle between the plane normals of two merged regions")
    guard_rms_factor: float = param(0.35, min=0, unit=EDGE,
                                    doc="planarity guard: RMS distance allowed on a clean mesh, x median edge length")
    guard_rms_ratio: float = param(1.5, min=0,
                                   doc="planarity guard: RMS distance allowed, x the two regions' own area-weighted RMS")
    guard_min_faces: int = param(30, min=0, unit="faces",
                                 doc="regions smaller than this many faces skip the guard's angle and RMS tests (too "
                                     "small for a trustworthy plane) but must lie on the plane of the region they join, "
                                     "unless their robust plane is a well-determined small plane "
                                     "(``small_plane_normal_error_deg``): then the guard trusts it as it trusts a large one")
    min_region_faces: int = param(30, min=0, unit="faces",
                                  doc="regions with fewer faces than this are merged into their best neighbour after "
                                      "the main merging, whatever their distance, unless they are a well-determined "
                                      "small plane (``small_plane_normal_error_deg``)")
    small_plane_normal_error_deg: float = param(3.0, min=0, max=90, unit="deg",
                                                doc="a region of fewer than ``min_region_faces`` (or, in the "
                                                    "rectification, ``guard_min_faces``) faces still counts as a plane "
                                                    "when it covers ``split_min_area`` and its fitted normal's standard "
                                                    "error, noise / sqrt(faces x its smaller in-plane variance), is at most "
                                                    "this: a 3 m² dormer slope of 18 faces on a coarse mesh (0 = off).  "
                                                    "Judged on the region's robust plane (its inliers), such a plane is "
                                                    "also trusted by the guard and let stand by the width rule when at "
                                                    "least ``min_width_factor`` edges wide (sqrt(12 x that variance)) and "
                                                    "not between the planes of two trusted neighbours (a crease's bent "
                                                    "faces)")
    min_width_factor: float = param(2.0, min=0, unit=EDGE,
                                    doc="regions whose mean width (2 x area / perimeter) is below this factor x median "
                                        "edge length are slivers along creases and are merged the same way")
    rectify_iterations: int = param(24, min=0,
                                    doc="boundary rectification passes: boundary faces move to the adjacent planar "
                                        "region whose plane fits them better (0 disables)")
    planar_fraction: float = param(0.8, min=0, max=1,
                                   doc="a region is a plane model for rectification when this share of its area lies "
                                       "on its robust plane (normal within ``guard_angle_deg``, within 3 noise levels); "
                                       "a strip of a neighbour's faces along its border does not tilt that plane")
    split_host_share: float = param(0.4, min=0, max=1,
                                    doc="a region whose robust plane holds this share of its area is a host that "
                                        "faces off that plane split from (two levels of a step: the larger holds "
                                        "about half)")
    split_sigmas: float = param(3.0, min=0,
                                doc="after rectification, connected faces of a plane region farther than this many "
                                    "noise levels from its plane become a region of their own (a dormer cheek, a "
                                    "step, an annex roof the merging took in); 0 disables")
    split_min_area: float = param(1.0, min=0, unit="m²",
                                  doc="... when they cover at least this area (mesh units squared), at least "
                                      "``guard_min_faces`` faces and ``min_width_factor`` edges of mean width")
    bent_sigmas: float = param(2.5, min=0,
                               doc="after rectification, a region whose plane's RMS exceeds this many noise levels "
                                   "(the median plane RMS of the regions of ``guard_min_faces`` faces or more, at least "
                                   "``bent_min_rms``) is parted into "
                                   "two planes when they fit it (two slopes a few degrees apart that grew into one "
                                   "region on a coarse noisy mesh); 0 disables")
    bent_min_rms: float = param(0.01, min=0, unit="m",
                                doc="the noise level of the bent-region test is at least this (clean meshes measure none)")
    outlier_cost: float = param(9.0, min=0, doc="rectification cost of keeping a face in a non-planar region")
    smoothness: float = param(1.0, min=0, doc="rectification cost per neighbour with another label")
    rectify_sigma_factor: float = param(0.1, min=0, exclusive_min=True, unit=EDGE,
                                        doc="floor of the rectification's distance unit, x median edge length")
    rectify_normal_weight: float = param(0.02, min=0,
                                         doc="weight of normal disagreement against distance in rectification")


@config_class
class RoofConfig:
    max_tilt_deg: float = param(80.0, min=0, max=90, unit="deg",
                                doc="segments whose normal is within this of vertical (and that face up) are roof candidates")
    min_area: float = param(1.0, min=0, unit="m²",
                            doc="roof planes are at least this large (a dormer cheek is 2-3 m²; smaller segments are "
                                "noise, chimney sides or clutter)")
    min_area_edge_factor: float = param(20.0, min=0, unit="x median edge length²",
                                        doc="and at least this factor times the squared median edge length (about "
                                            "2.3 triangles of median size per unit: 20 is about 46 triangles) ...")
    small_plane_normal_error_deg: float = param(3.0, min=0, max=90, unit="deg",
                                                doc="... or, smaller, a well-determined plane: the test of "
                                                    "merge.small_plane_normal_error_deg with this bound (a 2.8 m² "
                                                    "dormer slope of 7-9 faces at 52 cm edges; 0 = off)")
    ground_max_height: float = param(1.0, min=0, unit="m",
                                     doc="ground: near-horizontal segments whose lowest point is within this of the "
                                         "lowest point of the segments of at least ``min_area`` (a spike below the "
                                         "ground does not count)")
    ground_max_tilt_deg: float = param(10.0, min=0, max=90, unit="deg",
                                       doc="ground segments are at most this far from horizontal")
    min_width: float = param(0.5, min=0, unit="m",
                             doc="roof planes' footprints are at least this wide on average (2 x area / perimeter of "
                                 "the plane projected on the ground, in mesh units: metres), which keeps parapet caps, "
                                 "wall tops and a parapet's inner wall fitted with its cap as a steep plane out")
    release_angle_deg: float = param(30.0, min=0, max=180, unit="deg",
                                     doc="before the rules: faces of a segment with a dominant plane that face more than "
                                         "this away from it and lie off it (``release_sigmas``) leave it as segments of "
                                         "their own (a dormer's wall strip taken in by its roof slope; 0 = off)")
    release_sigmas: float = param(3.0, min=0,
                                  doc="... farther than this many noise levels (the robust noise level of the mesh's "
                                      "segments, with a floor of a tenth of the median edge)")
    max_normal_spread_deg: float = param(20.0, min=0, max=90, unit="deg",
                                         doc="and their (filtered) face normals agree with the plane: the area-weighted "
                                             "median angle between them is at most this (a few degrees on a noisy "
                                             "plane, 45 for two perpendicular walls in one segment, more in a tree crown)")
    max_rms_sigmas: float = param(20.0, min=0,
                                  doc="and they are planes: RMS distance of their faces at most this many noise levels "
                                      "(the robust noise level of the mesh's segments; a tree crown's facets lie metres off "
                                      "any plane) ...")
    max_rms_factor: float = param(0.25, min=0, unit=EDGE,
                                  doc="... or this factor x median edge length, whichever is larger")
    max_rms: float = param(0.3, min=0, unit="m",
                           doc="... and never above this: no roof plane is rougher (a tree crown is)")
    min_height_above_ground: float = param(2.0, min=0, unit="m",
                                           doc="and their mean height is at least this above the ground (mesh units: "
                                               "metres; the roofs of cars in a reconstructed scene stay below it) ...")
    vehicle_max_area: float = param(15.0, min=0, unit="m²",
                                    doc="... a rule only for candidates smaller than this (a vehicle's roof: a pickup "
                                        "is 5.5 x 2 m, 11 m², a car's roof 2-4 m², the synthetic cars' box tops 7.9 m²); "
                                        "larger ones need only be ``ground_max_height`` above the ground (a 20 m² "
                                        "annex roof 1.45 m up, Fürth DEBY_LOD2_2870516)")
    isolated_max_area: float = param(50.0, min=0, unit="m²",
                                     doc="a roof candidate smaller than this must share at least "
                                         "``min_carrier_contact`` of its border with walls or other roof candidates "
                                         "(the planar bits of a tree crown are bordered by the crown)")
    min_carrier_contact: float = param(0.25, min=0, max=1,
                                       doc="share of the border of a small roof candidate on walls or other roof candidates")
    join_angle_deg: float = param(4.0, min=0, max=180, unit="deg",
                                  doc="adjacent roof segments are one plane when their normals differ by at most this")
    join_error_sigmas: float = param(3.0, min=0,
                                     doc="... or by at most this many standard errors of the two normals "
                                         "(``normal_error_deg``, combined), never more than ``join_max_angle_deg``: the two "
                                         "halves of a 7 m² dormer slope at 28 cm edges and 3 cm noise, 22 and 26 faces, "
                                         "fitted 9.5° apart (3D BAG 0503100000031927); 0 turns this off")
    join_max_angle_deg: float = param(15.0, min=0, max=180, unit="deg",
                                      doc="the most that ``join_error_sigmas`` lets two joined normals differ")
    join_step_sigmas: float = param(4.0, min=0,
                                    doc="... unless their joint fit implies a step between them of more than this many "
                                        "noise levels (robust: see rooftops.roofs.planes.noise_level): a lower annex, one level "
                                        "of a stepped flat roof")
    join_step_factor: float = param(0.5, min=0, unit=EDGE,
                                    doc="... or of this factor x median edge length, whichever is larger")
    object_max_area: float = param(30.0, min=0, unit="m²",
                                   doc="roof objects (chimneys, tanks, antennas): raised parts bounded only by roof "
                                       "planes, of at most this total surface area")
    outline_tolerance_factor: float = param(1.5, min=0, unit=EDGE,
                                            doc="roof-plane outlines are simplified (Douglas-Peucker) with this factor "
                                                "x median edge length")
    flat_slope_deg: float = param(5.0, min=0, max=90, unit="deg",
                                  doc="planes within this of horizontal count as flat (slope 0) for the roof type")
    type_angle_tolerance_deg: float = param(15.0, min=0, max=180, unit="deg",
                                            doc="aspects / slopes within this count as the same direction / pitch for "
                                                "the roof type")
    north_deg: float = param(0.0, min=-360, max=360, unit="deg",
                             doc="clockwise angle from the +y axis of the input to north (0: +y is north)")


@config_class
class SegmentConfig:
    seed: int = param(0, min=0, doc="random seed (K-means)")
    up: str = param("z", choices=("z", "y"), doc="up axis of the input mesh")
    intake: IntakeConfig = section(IntakeConfig, doc="mesh clean-up")
    denoise: DenoiseConfig = section(DenoiseConfig, doc="normal filtering of noisy meshes")
    sharp: SharpConfig = section(SharpConfig, doc="sharp edges")
    curvature: CurvatureConfig = section(CurvatureConfig, doc="curvature tensors")
    classify: ClassifyConfig = section(ClassifyConfig, doc="vertex classification (K-means)")
    grow: GrowConfig = section(GrowConfig, doc="region growing")
    merge: MergeConfig = section(MergeConfig, doc="region merging")
    roof: RoofConfig = section(RoofConfig, doc="roof planes")
    render: RenderConfig = section(RenderConfig, doc="images of the result")


register_section("segment", SegmentConfig)
