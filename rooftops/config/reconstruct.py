"""Parameters of the photogrammetry (``rooftops reconstruct``), one class per stage."""

from __future__ import annotations

from .base import config_class, param, register_section, section


@config_class
class ImagesConfig:
    min_size: int = param(200, min=1, max=65536, unit="px", doc="images smaller than this (either side) are refused")
    extensions: str = param(".jpg,.jpeg,.png,.tif,.tiff", doc="extensions read (case-insensitive), comma-separated")
    rig: str | None = param(None,
                            doc="COLMAP rig-config JSON of the camera rig (image_prefix, ref_sensor, cam_from_rig_*; "
                                "`--rig`); null: IMAGE_DIR/rig_config.json (or that of its only sub-folder holding one), if any")
    folder_rig: bool = param(False,
                             doc="without a rig file: the camera folders are one rig with unknown sensor poses "
                                 "(estimated after mapping)")


@config_class
class FeaturesConfig:
    max_image_size: int = param(1600, min=16, max=32768, unit="px",
                                doc="SIFT runs on images downscaled to at most this size (longest side)")
    max_num_features: int = param(4096, min=1, doc="SIFT features per image at most")
    num_threads: int = param(0, min=0, doc="threads for extraction and matching (0: all cores)")


@config_class
class MatchingConfig:
    mode: str = param("auto", choices=("auto", "spatial", "sequential", "exhaustive"),
                      doc='"auto": spatial with GPS priors, else exhaustive up to ``exhaustive_max_images``, else sequential')
    spatial_max_neighbors: int = param(20, min=1, unit="images",
                                       doc="spatial matching: this many nearest neighbours by GPS")
    spatial_max_distance: float = param(100.0, min=0, exclusive_min=True, unit="m",
                                        doc="spatial matching: neighbours within this distance")
    sequential_overlap: int = param(10, min=1, unit="images", doc="sequential matching overlap")
    exhaustive_max_images: int = param(60, min=0, unit="images",
                                       doc='"auto" matches exhaustively up to this many images')


@config_class
class MappingConfig:
    mapper: str = param("incremental", choices=("incremental", "global"), doc='"incremental" or "global"')
    min_registered_fraction: float = param(0.5, min=0, max=1,
                                           doc="fewer registered images than this share stops the run (the report "
                                               "names the others)")
    use_rig: bool = param(True,
                          doc="use the rig of the images stage (one pose per exposure, the cameras rigid in it)")
    refine_rig: bool = param(False,
                             doc="bundle adjustment refines the given sensor poses of the rig (false: kept as given)")


@config_class
class DenseConfig:
    max_image_size: int = param(800, min=16, max=32768, unit="px",
                                doc="images are undistorted and downscaled to at most this size for stereo")
    num_sources: int = param(4, min=1, unit="images", doc="source views per reference image")
    block_size: int = param(3, min=1, max=255, unit="px", doc="SGBM block size (odd)")
    num_disparities: int = param(1024, min=16, max=4096, unit="px",
                                 doc="largest SGBM disparity search range of a pair (a multiple of 16): a ceiling on "
                                     "time and memory; each pair searches the residual parallax its sparse points "
                                     "need, at most ``max_disparity_share`` of the image width; wider needs lower "
                                     "the pair's rectified resolution")
    max_disparity_share: float = param(0.75, min=0, max=1, exclusive_min=True,
                                       doc="a pair's SGBM search range is at most this share of the reference "
                                           "image's width (it scales with the image, not a pixel count; wider "
                                           "would leave little of the rectified pair to match)")
    min_consistent_views: int = param(1, min=0, unit="images",
                                      doc="a depth survives when at least this many other views agree within "
                                          "``consistency``")
    consistency: float = param(0.01, min=0, max=1, exclusive_min=True,
                               doc="relative depth agreement of the consistency check")
    use_patch_match: bool = param(True, doc="use COLMAP PatchMatch where pycolmap has CUDA")


@config_class
class MeshConfig:
    voxel_size: float = param(0.05, min=0, exclusive_min=True, unit="m", doc="point-cloud voxel size before meshing")
    poisson_depth: int = param(9, min=1, max=16, doc="screened Poisson octree depth")
    density_quantile: float = param(0.05, min=0, max=1, exclusive_max=True,
                                    doc="vertices of the lowest-density quantile are trimmed")
    crop_margin: float = param(5.0, min=0, unit="m", doc="crop to the sparse points' extent plus this margin; 0 disables")
    max_hole_area: float = param(4.0, min=0, unit="m²",
                                 doc="holes the trimming cuts into the surface (no depth there: shadowed or grazing "
                                     "parts) up to this area keep the Poisson surface; 0 disables")
    target_faces: int = param(200000, min=0, unit="faces", doc="decimate to at most this many faces (0: no decimation)")


@config_class
class GeoreferenceConfig:
    gcp: str | None = param(None,
                            doc="ground control points in OpenDroneMap's gcp_list.txt format (`--gcp`); null: a "
                                "gcp_list.txt in IMAGE_DIR or its parent, if any. GCPs override GPS")
    crs: str = param("auto",
                     doc='output CRS (EPSG:<code> or a PROJ string, projected, metres); "auto": the GCP file\'s '
                         "CRS with GCPs, the site's WGS84 UTM zone with GPS only")
    scale: float | None = param(None, min=0, exclusive_min=True, unit="m/unit",
                                doc="without GPS and GCPs: metres per model unit (known from a measured distance); "
                                    "null: the scale stays unknown and the metric stages refuse the model")
    gps_accuracy_m: float = param(5.0, min=0, exclusive_min=True, unit="m",
                                  doc="accuracy of the images' GPS positions: a registered camera further than this "
                                      "from its GPS position after the fit disagrees with it (the run stops, "
                                      "naming the images)")
    gcp_accuracy_m: float = param(0.5, min=0, exclusive_min=True, unit="m",
                                  doc="a GCP further than this from its surveyed position after the fit is an "
                                      "outlier of the robust similarity (reported, not used)")
    gcp_max_reprojection_px: float = param(4.0, min=0, exclusive_min=True, unit="px",
                                           doc="GCP observations reprojecting worse than this after "
                                               "triangulation are dropped (a mis-clicked marker)")


@config_class
class ReconstructConfig:
    seed: int = param(0, min=0, doc="random seed")
    images: ImagesConfig = section(ImagesConfig, doc="the images read")
    features: FeaturesConfig = section(FeaturesConfig, doc="SIFT features")
    matching: MatchingConfig = section(MatchingConfig, doc="feature matching")
    mapping: MappingConfig = section(MappingConfig, doc="structure from motion")
    dense: DenseConfig = section(DenseConfig, doc="depth maps")
    mesh: MeshConfig = section(MeshConfig, doc="fusion and meshing")
    georeference: GeoreferenceConfig = section(GeoreferenceConfig,
                                               doc="the output CRS: ground control points, GPS, or a known scale")


register_section("reconstruct", ReconstructConfig)
