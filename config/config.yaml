# rooftops workflow configuration, checked at start-up by workflow/schemas/config.schema.yaml.
# Generated from the declarations of rooftops/config/ (python scripts/make_config.py); copy it
# and pass --configfile to change it.  Results: results/<dataset>/, results/summary/accuracy.{md,html}.
# Each parameter's comment ends with its unit in [brackets]; its range is in the schema.

# Synthetic UAV datasets (presets of synthetic/presets, or archetypes) rendered into
# resources/datasets/<preset>/ and run through the whole workflow: images -> cameras ->
# mesh -> per-building tiles -> roof planes -> scores against their exact ground truth.
synthetic:
  presets: [gable, mansard, flat, dormer]
  images: 40      # images per dataset (null: as many as the preset's flight plan needs); 40 = 2 lines of 4
                  # exposures: with 30 (2 x 3) the mansard's steep slopes had too few views (roofs 79 % complete)
  size: 800x600   # image size, WxH (null: the preset's own, 1600x1200 by default)
  gsd: 0.07       # nadir ground sample distance, m (null: the preset's own); sets the flying height (37 m at 800x600)
  seed: 0

# Synthetic building meshes without images (exact labels), segmented directly.
buildings:
  archetypes: []  # any of: flat gable hip mansard cross_gable dormer chimney complex
  faces: 50000    # approximate triangles per building
  seed: 0
  noise: 0.0      # Gaussian vertex noise, fraction of the building size

# Your own image folders, one dataset each, named after the folder (a folder called images after its parent, as
# OpenDroneMap does: flights/north/images -> north; not summary, benchmarks or config), e.g. [flights/north, flights/south].
image_folders: []

# Or a sample sheet (tab-separated, header row, one dataset per row;
# checked by workflow/schemas/samples.schema.yaml):
#   name           the dataset's name (results/<name>/; not summary, benchmarks or config)
#   images         a folder of images (nadir + obliques, GPS EXIF used)  } exactly one
#   mesh           a ready mesh (PLY/OBJ/OFF/STL/glTF): no reconstruction } of the two
#   rig            optional: COLMAP rig configuration (JSON) of the images
#   gcp            optional: ground control points (OpenDroneMap's gcp_list.txt) of the
#                  images; empty: a gcp_list.txt in the images folder or its parent
#   manual_planes  optional: manually counted roof planes (the count table)
#   labels         optional: ground truth, a PLY with an integer face property
#                  (evaluate.label_property) in the frame of the mesh / reconstruction
# Relative paths are relative to the working directory.  Example: config/datasets.example.tsv
samples: null

# Photogrammetry (`rooftops reconstruct`, rooftops.config.ReconstructConfig).
reconstruct:
  seed: 0  # random seed
  images:  # the images read
    min_size: 200  # images smaller than this (either side) are refused [px]
    extensions: .jpg,.jpeg,.png,.tif,.tiff  # extensions read (case-insensitive), comma-separated
    rig: null  # COLMAP rig-config JSON of the camera rig (image_prefix, ref_sensor, cam_from_rig_*; `--rig`); null: IMAGE_DIR/rig_config.json (or that of its only sub-folder holding one), if any
    folder_rig: false  # without a rig file: the camera folders are one rig with unknown sensor poses (estimated after mapping)
  features:  # SIFT features
    max_image_size: 1600  # SIFT runs on images downscaled to at most this size (longest side) [px]
    max_num_features: 4096  # SIFT features per image at most
    num_threads: 0  # threads for extraction and matching (0: all cores)
  matching:  # feature matching
    mode: auto  # "auto": spatial with GPS priors, else exhaustive up to ``exhaustive_max_images``, else sequential
    spatial_max_neighbors: 20  # spatial matching: this many nearest neighbours by GPS [images]
    spatial_max_distance: 100.0  # spatial matching: neighbours within this distance
    sequential_overlap: 10  # sequential matching overlap [images]
    exhaustive_max_images: 60  # "auto" matches exhaustively up to this many images
  mapping:  # structure from motion
    mapper: incremental  # "incremental" or "global"
    min_registered_fraction: 0.5  # fewer registered images than this share stops the run (the report names the others)
    use_rig: true  # use the rig of the images stage (one pose per exposure, the cameras rigid in it)
    refine_rig: false  # bundle adjustment refines the given sensor poses of the rig (false: kept as given)
  dense:  # depth maps
    max_image_size: 800  # images are undistorted and downscaled to at most this size for stereo [px]
    num_sources: 4  # source views per reference image [images]
    block_size: 3  # SGBM block size (odd) [px]
    num_disparities: 1024  # largest SGBM disparity search range of a pair (a multiple of 16): a ceiling on time and memory; each pair searches the residual parallax its sparse points need, at most ``max_disparity_share`` of the image width; wider needs lower the pair's rectified resolution [px]
    max_disparity_share: 0.75  # a pair's SGBM search range is at most this share of the reference image's width (it scales with the image, not a pixel count; wider would leave little of the rectified pair to match)
    min_consistent_views: 1  # a depth survives when at least this many other views agree within ``consistency`` [images]
    consistency: 0.01  # relative depth agreement of the consistency check
    use_patch_match: true  # use COLMAP PatchMatch where pycolmap has CUDA
  mesh:  # fusion and meshing
    voxel_size: 0.05  # point-cloud voxel size before meshing
    poisson_depth: 9  # screened Poisson octree depth
    density_quantile: 0.05  # vertices of the lowest-density quantile are trimmed
    crop_margin: 5.0  # crop to the sparse points' extent plus this margin; 0 disables
    max_hole_area: 4.0  # holes the trimming cuts into the surface (no depth there: shadowed or grazing parts) up to this area keep the Poisson surface; 0 disables [m²]
    target_faces: 200000  # decimate to at most this many faces (0: no decimation)
  georeference:  # the output CRS: ground control points, GPS, or a known scale
    gcp: null  # ground control points in OpenDroneMap's gcp_list.txt format (`--gcp`); null: a gcp_list.txt in IMAGE_DIR or its parent, if any. GCPs override GPS
    crs: auto  # output CRS (EPSG:<code> or a PROJ string, projected, metres); "auto": the GCP file's CRS with GCPs, the site's WGS84 UTM zone with GPS only
    scale: null  # without GPS and GCPs: metres per model unit (known from a measured distance); null: the scale stays unknown and the metric stages refuse the model [m/unit]
    gps_accuracy_m: 5.0  # accuracy of the images' GPS positions: a registered camera further than this from its GPS position after the fit disagrees with it (the run stops, naming the images)
    gcp_accuracy_m: 0.5  # a GCP further than this from its surveyed position after the fit is an outlier of the robust similarity (reported, not used)
    gcp_max_reprojection_px: 4.0  # GCP observations reprojecting worse than this after triangulation are dropped (a mis-clicked marker) [px]

# Per-building tiles of a mesh (`rooftops tiles`, rooftops.config.TileConfig): each tile is segmented as its own job.
tiles:
  enabled: true  # split the mesh into per-building tiles (false: one tile holding every face)
  cell_size: 0.5  # edge of the raster cells of the ground model and the footprints; it grows by itself where the mesh would need more than 25 million cells
  ground: csf  # ground model: csf, the cloth simulation filter (Zhang et al. 2016, as CloudCompare has it) on the mesh's points, follows slopes and embankments; opening, a grey opening of the lowest heights with a window of ground_window (level ground only: it cuts slopes and banks into raised terraces)
  ground_window: 60.0  # ground opening: the ground is a grey opening of the lowest heights with a window this wide: it must be wider than the widest building (courtyards aside)
  csf_cloth_resolution: 1.0  # ground csf: spacing of the cloth's particles (about 2 x the points' spacing or coarser; coarser bridges wider buildings, finer follows sharper banks) [m]
  csf_rigidness: 2  # ground csf: stiffness of the cloth: 1 steep slopes, 2 terraced or gently sloping ground, 3 flat ground
  csf_class_threshold: 0.5  # ground csf: points within this of the settled cloth are ground [m]
  csf_iterations: 500  # ground csf: cloth simulation steps [iterations]
  csf_slope_smooth: true  # ground csf: post-process the cloth on steep slopes (CSF's bSloopSmooth)
  min_height: 2.0  # faces whose centroid is at least this high above the ground are raised (cars and garden walls stay below it) [m]
  gap: 1.0  # raised parts closer than this are one component
  min_footprint_area: 30.0  # components whose footprint covers at least this are buildings; the raised faces of smaller ones (trees, cars, sheds) are in no tile [m²]
  min_wall_height: 0.0  # and, when this is above 0, walls: steep faces (over 60° from horizontal) on or beside the footprint of at least this area per metre of its raster outline.  Off by default: reconstructed houses have 0-1.8 (the tiny preset's walls are trimmed away entirely), the raised terrain of the Brighton park 0.07-0.1; 0.2 keeps such terrain out where walls are seen
  vegetation_exg: 0.06  # with vertex colours (``rooftops reconstruct`` writes them): a face is green where the excess-green index 2g - r - b of its colour's chromaticity (r + g + b = 1) is at least this; grey and white roofs have about 0, red and brown ones less (brown 150/100/60: -0.03), lit grass and leaves more (0.02-0.1 is the sensible range)
  max_vegetation_share: 0.5  # a candidate whose raised faces are green on more than this share of their area is vegetation (trees, a grassed mound or embankment), no building; 1 keeps green candidates, a mossy or green roof may need 0.8 or so
  margin: 4.0  # every face within this of a building's footprint joins the tile of the nearest building: a ring of ground for the segmentation to find the ground
  remesh: true  # with the dense points (``rooftops tiles --points``; the workflow passes the reconstruction's fused.ply): every building's tile is meshed again from its own points at full density, the scene mesh (decimated to reconstruct.mesh.target_faces) only finds the footprints; false, or without points: the tiles are cut from the scene mesh
  mesh_edge: 0.0  # target edge length of the tiles' meshes from the points; 0: three times the sampling distance of the points (the square root of the surface area per point: the fusion voxel or the depth maps' ground sample distance, whichever is coarser), so the density follows the flight
  max_tile_faces: 1000000  # a tile's mesh from the points has at most about this many faces: its edge grows where a large building would need more (the memory and time of one segmentation job)
  render: true  # write tiles.png, the mesh coloured by tile

# Segmentation (`rooftops segment`, rooftops.config.SegmentConfig; lengths are factors of the median edge length).
segment:
  seed: 0  # random seed (K-means)
  up: z  # up axis of the input mesh
  intake:  # mesh clean-up
    merge_tolerance: 1.0e-06  # vertices closer than this factor times the median edge length are merged
    min_face_area: 1.0e-10  # faces whose area is below this factor times the median face area are dropped
  denoise:  # normal filtering of noisy meshes
    mode: auto  # "auto": filter only meshes whose median dihedral angle exceeds ``auto_threshold_deg`` (noisy photogrammetric meshes); "on" / "off" force it.
    auto_threshold_deg: 6.0  # median dihedral angle above which "auto" filters the normals [deg]
    normal_error_deg: 1.5  # the plane patches of the robust normals are as wide as a plane fit needs to have this normal error at the mesh's measured vertex noise and density (radius sqrt(2 sigma / (error sqrt(pi rho))), sigma the noise, rho vertices per m²) [deg]
    min_patch_radius_factor: 1.5  # the patch radius is at least this, x median edge length
    max_patch_radius_factor: 4.0  # the patch radius is at most this, x median edge length (a ceiling on the cost on very noisy meshes)
    patch_spacing_factor: 0.5  # the plane patches are centred on one vertex per cell of a grid of this x the patch radius (0: a patch per vertex, the cost growing with the patch's area on noisy meshes)
    normal_iterations: 5  # bilateral normal filtering iterations after the patch normals
    sigma_spatial: 2.0  # spatial Gaussian width, as a factor of the median edge length
    sigma_normal: 0.2  # range Gaussian width on normal differences (|n_i - n_j|, 0..2)
    propagation_passes: 3  # passes in which a face that lies off its patch's plane and whose own normal contradicts it takes a neighbour face's better-fitting patch (0: none)
    propagation_sigmas: 3.0  # a face's own normal contradicts its patch beyond this many of its normal errors (sigma sqrt(sum |e|²) / 2A at the measured vertex noise sigma, at least the median face's)
  sharp:  # sharp edges
    angle_deg: 25.0  # an edge is sharp when the angle between its two face normals exceeds this [deg]
    enrich: true  # subdivide triangles whose three vertices are all sharp (ALGORITHM.md §1)
  curvature:  # curvature tensors
    neighbourhood: geodesic  # "geodesic" (faces reached within ``radius``) or "ring" (n-ring)
    radius_factor: 2.5  # geodesic radius as a factor of the median edge length
    rings: 2  # n for the ring neighbourhood
    include_sharp_edges: false  # include sharp edges in the tensor of the vertex classification.  Off by default: sharp edges bound regions by themselves, and leaving them out keeps planes next to a crease at curvature 0 instead of a band of "bent" vertices along every ridge.  The boundary curvature c_ij used in merging always includes them.
  classify:  # vertex classification (K-means)
    clusters: 5  # K of the K-means on (|K_min|, |K_max|)
    merge_tolerance: 0.04  # cluster regularisation: centres closer than this (in curvature x radius, dimensionless) are merged
    n_init: 1  # K-means restarts (k-means++ seeding makes one enough on 2-D features)
    max_iter: 100  # K-means iterations at most
  grow:  # region growing
    max_normal_angle_deg: 15.0  # a triangle joins a region only if its normal is within this angle of the seed triangle's normal (0 = the thesis's rule alone; see README) [deg]
    leftover_max_iterations: 1000  # how unlabelled leftovers are assigned: to the neighbour region whose normal agrees best (they join across non-sharp edges first); at most this many passes
  merge:  # region merging
    threshold: 0.25  # stop when the smallest D_ij exceeds this (dimensionless, see README)
    target_regions: 0  # or when this many regions remain (0 = no target)
    small_area: 10.0  # S_ij reference area (mesh units squared): merges that absorb a region smaller than this are cheaper (the thesis used 1 % of the mesh area, which made the result depend on how much ground and how many neighbours a tile holds) [m²]
    guard: true  # planarity guard: refuse merges of two regions whose plane normals differ by more than ``guard_angle_deg``, or whose merged plane's RMS distance exceeds sqrt((guard_rms_factor x median edge)^2 + (guard_rms_ratio x the two regions' own area-weighted RMS)^2) — the second term lets noisy meshes merge pieces of one plane
    guard_angle_deg: 12.0  # planarity guard: largest angle between the plane normals of two merged regions [deg]
    guard_rms_factor: 0.35  # planarity guard: RMS distance allowed on a clean mesh, x median edge length
    guard_rms_ratio: 1.5  # planarity guard: RMS distance allowed, x the two regions' own area-weighted RMS
    guard_min_faces: 30  # regions smaller than this many faces skip the guard's angle and RMS tests (too small for a trustworthy plane) but must lie on the plane of the region they join, unless their robust plane is a well-determined small plane (``small_plane_normal_error_deg``): then the guard trusts it as it trusts a large one
    min_region_faces: 30  # regions with fewer faces than this are merged into their best neighbour after the main merging, whatever their distance, unless they are a well-determined small plane (``small_plane_normal_error_deg``)
    small_plane_normal_error_deg: 3.0  # a region of fewer than ``min_region_faces`` (or, in the rectification, ``guard_min_faces``) faces still counts as a plane when it covers ``split_min_area`` and its fitted normal's standard error, noise / sqrt(faces x its smaller in-plane variance), is at most this: a 3 m² dormer slope of 18 faces on a coarse mesh (0 = off).  Judged on the region's robust plane (its inliers), such a plane is also trusted by the guard and let stand by the width rule when at least ``min_width_factor`` edges wide (sqrt(12 x that variance)) and not between the planes of two trusted neighbours (a crease's bent faces) [deg]
    min_width_factor: 2.0  # regions whose mean width (2 x area / perimeter) is below this factor x median edge length are slivers along creases and are merged the same way
    rectify_iterations: 24  # boundary rectification passes: boundary faces move to the adjacent planar region whose plane fits them better (0 disables)
    planar_fraction: 0.8  # a region is a plane model for rectification when this share of its area lies on its robust plane (normal within ``guard_angle_deg``, within 3 noise levels); a strip of a neighbour's faces along its border does not tilt that plane
    split_host_share: 0.4  # a region whose robust plane holds this share of its area is a host that faces off that plane split from (two levels of a step: the larger holds about half)
    split_sigmas: 3.0  # after rectification, connected faces of a plane region farther than this many noise levels from its plane become a region of their own (a dormer cheek, a step, an annex roof the merging took in); 0 disables
    split_min_area: 1.0  # ... when they cover at least this area (mesh units squared), at least ``guard_min_faces`` faces and ``min_width_factor`` edges of mean width [m²]
    bent_sigmas: 2.5  # after rectification, a region whose plane's RMS exceeds this many noise levels (the median plane RMS of the regions of ``guard_min_faces`` faces or more, at least ``bent_min_rms``) is parted into two planes when they fit it (two slopes a few degrees apart that grew into one region on a coarse noisy mesh); 0 disables
    bent_min_rms: 0.01  # the noise level of the bent-region test is at least this (clean meshes measure none)
    outlier_cost: 9.0  # rectification cost of keeping a face in a non-planar region
    smoothness: 1.0  # rectification cost per neighbour with another label
    rectify_sigma_factor: 0.1  # floor of the rectification's distance unit, x median edge length
    rectify_normal_weight: 0.02  # weight of normal disagreement against distance in rectification
  roof:  # roof planes
    max_tilt_deg: 80.0  # segments whose normal is within this of vertical (and that face up) are roof candidates [deg]
    min_area: 1.0  # roof planes are at least this large (a dormer cheek is 2-3 m²; smaller segments are noise, chimney sides or clutter)
    min_area_edge_factor: 20.0  # and at least this factor times the squared median edge length (about 2.3 triangles of median size per unit: 20 is about 46 triangles) ... [x median edge length²]
    small_plane_normal_error_deg: 3.0  # ... or, smaller, a well-determined plane: the test of merge.small_plane_normal_error_deg with this bound (a 2.8 m² dormer slope of 7-9 faces at 52 cm edges; 0 = off)
    ground_max_height: 1.0  # ground: near-horizontal segments whose lowest point is within this of the lowest point of the segments of at least ``min_area`` (a spike below the ground does not count)
    ground_max_tilt_deg: 10.0  # ground segments are at most this far from horizontal [deg]
    min_width: 0.5  # roof planes' footprints are at least this wide on average (2 x area / perimeter of the plane projected on the ground, in mesh units: metres), which keeps parapet caps, wall tops and a parapet's inner wall fitted with its cap as a steep plane out
    release_angle_deg: 30.0  # before the rules: faces of a segment with a dominant plane that face more than this away from it and lie off it (``release_sigmas``) leave it as segments of their own (a dormer's wall strip taken in by its roof slope; 0 = off) [deg]
    release_sigmas: 3.0  # ... farther than this many noise levels (the robust noise level of the mesh's segments, with a floor of a tenth of the median edge)
    max_normal_spread_deg: 20.0  # and their (filtered) face normals agree with the plane: the area-weighted median angle between them is at most this (a few degrees on a noisy plane, 45 for two perpendicular walls in one segment, more in a tree crown)
    max_rms_sigmas: 20.0  # and they are planes: RMS distance of their faces at most this many noise levels (the robust noise level of the mesh's segments; a tree crown's facets lie metres off any plane) ...
    max_rms_factor: 0.25  # ... or this factor x median edge length, whichever is larger
    max_rms: 0.3  # ... and never above this: no roof plane is rougher (a tree crown is) [m]
    min_height_above_ground: 2.0  # and their mean height is at least this above the ground (mesh units: metres; the roofs of cars in a reconstructed scene stay below it) ...
    vehicle_max_area: 15.0  # ... a rule only for candidates smaller than this (a vehicle's roof: a pickup is 5.5 x 2 m, 11 m², a car's roof 2-4 m², the synthetic cars' box tops 7.9 m²); larger ones need only be ``ground_max_height`` above the ground (a 20 m² annex roof 1.45 m up, Fürth DEBY_LOD2_2870516)
    isolated_max_area: 50.0  # a roof candidate smaller than this must share at least ``min_carrier_contact`` of its border with walls or other roof candidates (the planar bits of a tree crown are bordered by the crown) [m²]
    min_carrier_contact: 0.25  # share of the border of a small roof candidate on walls or other roof candidates
    join_angle_deg: 4.0  # adjacent roof segments are one plane when their normals differ by at most this [deg]
    join_error_sigmas: 3.0  # ... or by at most this many standard errors of the two normals (``normal_error_deg``, combined), never more than ``join_max_angle_deg``: the two halves of a 7 m² dormer slope at 28 cm edges and 3 cm noise, 22 and 26 faces, fitted 9.5° apart (3D BAG 0503100000031927); 0 turns this off
    join_max_angle_deg: 15.0  # the most that ``join_error_sigmas`` lets two joined normals differ [deg]
    join_step_sigmas: 4.0  # ... unless their joint fit implies a step between them of more than this many noise levels (robust: see rooftops.roofs.planes.noise_level): a lower annex, one level of a stepped flat roof
    join_step_factor: 0.5  # ... or of this factor x median edge length, whichever is larger
    object_max_area: 30.0  # roof objects (chimneys, tanks, antennas): raised parts bounded only by roof planes, of at most this total surface area [m²]
    outline_tolerance_factor: 1.5  # roof-plane outlines are simplified (Douglas-Peucker) with this factor x median edge length
    flat_slope_deg: 5.0  # planes within this of horizontal count as flat (slope 0) for the roof type [deg]
    type_angle_tolerance_deg: 15.0  # aspects / slopes within this count as the same direction / pitch for the roof type [deg]
    north_deg: 0.0  # clockwise angle from the +y axis of the input to north (0: +y is north) [deg]
  render:  # images of the result
    enabled: true  # write segments.png and roofs.png
    width: 1200  # image width [px]
    height: 900  # image height [px]
    azimuth_deg: 210.0  # viewing direction: azimuth clockwise from north [deg]
    elevation_deg: 35.0  # viewing direction: elevation above the horizon [deg]
    fov_deg: 30.0  # vertical field of view of the pinhole camera [deg]

# Thresholds of `rooftops evaluate` (rooftops.config.EvaluateConfig).
evaluate:
  overlap: 0.5  # a true and a predicted plane match when their overlap is at least this share of the area of each (ISPRS benchmark: 0.5)
  relation: 0.1  # overlaps of at least this share of either plane's area relate two planes (for the 1:M, N:1, N:M counts)
  large_plane_area: 10.0  # planes above this area are also scored separately [m²]
  transfer_max_distance: 0.5  # labels of a different mesh transfer to faces at most this far (mesh units) from it; farther faces count as not roof
  label_property: gt_plane  # name of the integer face property of a labelled PLY
