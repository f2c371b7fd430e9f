# JSON Schema of config/config.yaml (generated: python scripts/make_config.py).
$schema: https://json-schema.org/draft/2020-12/schema
description: rooftops workflow configuration
type: object
additionalProperties: false
$defs:
  finite:
    $comment: 'finite: not inf, -inf or nan (only nan lies in the empty range minimum
      1, maximum 0)'
    not:
      anyOf:
      - enum:
        - .inf
        - -.inf
      - type: number
        minimum: 1
        maximum: 0
  not_nan:
    $comment: not nan (the only number in the empty range minimum 1, maximum 0)
    not:
      type: number
      minimum: 1
      maximum: 0
required:
- synthetic
- buildings
- image_folders
- samples
- reconstruct
- tiles
- segment
- evaluate
properties:
  synthetic:
    type: object
    additionalProperties: false
    required:
    - presets
    - images
    - size
    - gsd
    - seed
    properties:
      presets:
        type: array
        items:
          enum:
          - chimney
          - chimneys
          - complex
          - cross_gable
          - dormer
          - flat
          - gable
          - gcp
          - hip
          - mansard
          - repeated
          - street
          - tiny
          - village
        uniqueItems: true
      images:
        type:
        - integer
        - 'null'
        minimum: 1
        maximum: 10000
      size:
        type:
        - string
        - 'null'
        pattern: ^[0-9]+x[0-9]+$
      gsd:
        type:
        - number
        - 'null'
        exclusiveMinimum: 0
        $ref: '#/$defs/finite'
      seed:
        type: integer
        minimum: 0
  buildings:
    type: object
    additionalProperties: false
    required:
    - archetypes
    - faces
    - seed
    - noise
    properties:
      archetypes:
        type: array
        items:
          enum:
          - flat
          - gable
          - hip
          - mansard
          - cross_gable
          - dormer
          - chimney
          - complex
        uniqueItems: true
      faces:
        type: integer
        minimum: 100
        maximum: 5000000
      seed:
        type: integer
        minimum: 0
      noise:
        type: number
        minimum: 0
        maximum: 1
        $ref: '#/$defs/finite'
  image_folders:
    type: array
    items:
      type: string
    uniqueItems: true
  samples:
    type:
    - string
    - 'null'
  reconstruct:
    type: object
    additionalProperties: false
    properties:
      seed:
        type: integer
        minimum: 0
        description: random seed
        default: 0
      images:
        description: the images read
        type: object
        additionalProperties: false
        properties:
          min_size:
            type: integer
            minimum: 1
            maximum: 65536
            description: images smaller than this (either side) are refused [px]
            default: 200
          extensions:
            type: string
            description: extensions read (case-insensitive), comma-separated
            default: .jpg,.jpeg,.png,.tif,.tiff
          rig:
            type:
            - string
            - 'null'
            description: 'COLMAP rig-config JSON of the camera rig (image_prefix,
              ref_sensor, cam_from_rig_*; `--rig`); null: IMAGE_DIR/rig_config.json
              (or that of its only sub-folder holding one), if any'
            default: null
          folder_rig:
            type: boolean
            description: 'without a rig file: the camera folders are one rig with
              unknown sensor poses (estimated after mapping)'
            default: false
      features:
        description: SIFT features
        type: object
        additionalProperties: false
        properties:
          max_image_size:
            type: integer
            minimum: 16
            maximum: 32768
            description: SIFT runs on images downscaled to at most this size (longest
              side) [px]
            default: 1600
          max_num_features:
            type: integer
            minimum: 1
            description: SIFT features per image at most
            default: 4096
          num_threads:
            type: integer
            minimum: 0
            description: 'threads for extraction and matching (0: all cores)'
            default: 0
      matching:
        description: feature matching
        type: object
        additionalProperties: false
        properties:
          mode:
            type: string
            enum:
            - auto
            - spatial
            - sequential
            - exhaustive
            description: '"auto": spatial with GPS priors, else exhaustive up to ``exhaustive_max_images``,
              else sequential'
            default: auto
          spatial_max_neighbors:
            type: integer
            minimum: 1
            description: 'spatial matching: this many nearest neighbours by GPS [images]'
            default: 20
          spatial_max_distance:
            type: number
            exclusiveMinimum: 0
            $ref: '#/$defs/finite'
            description: 'spatial matching: neighbours within this distance'
            default: 100.0
          sequential_overlap:
            type: integer
            minimum: 1
            description: sequential matching overlap [images]
            default: 10
          exhaustive_max_images:
            type: integer
            minimum: 0
            description: '"auto" matches exhaustively up to this many images'
            default: 60
      mapping:
        description: structure from motion
        type: object
        additionalProperties: false
        properties:
          mapper:
            type: string
            enum:
            - incremental
            - global
            description: '"incremental" or "global"'
            default: incremental
          min_registered_fraction:
            type: number
            minimum: 0
            maximum: 1
            $ref: '#/$defs/finite'
            description: fewer registered images than this share stops the run (the
              report names the others)
            default: 0.5
          use_rig:
            type: boolean
            description: use the rig of the images stage (one pose per exposure, the
              cameras rigid in it)
            default: true
          refine_rig:
            type: boolean
            description: 'bundle adjustment refines the given sensor poses of the
              rig (false: kept as given)'
            default: false
      dense:
        description: depth maps
        type: object
        additionalProperties: false
        properties:
          max_image_size:
            type: integer
            minimum: 16
            maximum: 32768
            description: images are undistorted and downscaled to at most this size
              for stereo [px]
            default: 800
          num_sources:
            type: integer
            minimum: 1
            description: source views per reference image [images]
            default: 4
          block_size:
            type: integer
            minimum: 1
            maximum: 255
            description: SGBM block size (odd) [px]
            default: 3
          num_disparities:
            type: integer
            minimum: 16
            maximum: 4096
            description: 'largest SGBM disparity search range of a pair (a multiple
              of 16): a ceiling on time and memory; each pair searches the residual
              parallax its sparse points need, at most ``max_disparity_share`` of
              the image width; wider needs lower the pair''s rectified resolution
              [px]'
            default: 1024
          max_disparity_share:
            type: number
            exclusiveMinimum: 0
            maximum: 1
            $ref: '#/$defs/finite'
            description: a pair's SGBM search range is at most this share of the reference
              image's width (it scales with the image, not a pixel count; wider would
              leave little of the rectified pair to match)
            default: 0.75
          min_consistent_views:
            type: integer
            minimum: 0
            description: a depth survives when at least this many other views agree
              within ``consistency`` [images]
            default: 1
          consistency:
            type: number
            exclusiveMinimum: 0
            maximum: 1
            $ref: '#/$defs/finite'
            description: relative depth agreement of the consistency check
            default: 0.01
          use_patch_match:
            type: boolean
            description: use COLMAP PatchMatch where pycolmap has CUDA
            default: true
      mesh:
        description: fusion and meshing
        type: object
        additionalProperties: false
        properties:
          voxel_size:
            type: number
            exclusiveMinimum: 0
            $ref: '#/$defs/finite'
            description: point-cloud voxel size before meshing
            default: 0.05
          poisson_depth:
            type: integer
            minimum: 1
            maximum: 16
            description: screened Poisson octree depth
            default: 9
          density_quantile:
            type: number
            minimum: 0
            exclusiveMaximum: 1
            $ref: '#/$defs/finite'
            description: vertices of the lowest-density quantile are trimmed
            default: 0.05
          crop_margin:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: crop to the sparse points' extent plus this margin; 0 disables
            default: 5.0
          max_hole_area:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: 'holes the trimming cuts into the surface (no depth there:
              shadowed or grazing parts) up to this area keep the Poisson surface;
              0 disables [m²]'
            default: 4.0
          target_faces:
            type: integer
            minimum: 0
            description: 'decimate to at most this many faces (0: no decimation)'
            default: 200000
      georeference:
        description: 'the output CRS: ground control points, GPS, or a known scale'
        type: object
        additionalProperties: false
        properties:
          gcp:
            type:
            - string
            - 'null'
            description: 'ground control points in OpenDroneMap''s gcp_list.txt format
              (`--gcp`); null: a gcp_list.txt in IMAGE_DIR or its parent, if any.
              GCPs override GPS'
            default: null
          crs:
            type: string
            description: 'output CRS (EPSG:<code> or a PROJ string, projected, metres);
              "auto": the GCP file''s CRS with GCPs, the site''s WGS84 UTM zone with
              GPS only'
            default: auto
          scale:
            type:
            - number
            - 'null'
            exclusiveMinimum: 0
            $ref: '#/$defs/finite'
            description: 'without GPS and GCPs: metres per model unit (known from
              a measured distance); null: the scale stays unknown and the metric stages
              refuse the model [m/unit]'
            default: null
          gps_accuracy_m:
            type: number
            exclusiveMinimum: 0
            $ref: '#/$defs/finite'
            description: 'accuracy of the images'' GPS positions: a registered camera
              further than this from its GPS position after the fit disagrees with
              it (the run stops, naming the images)'
            default: 5.0
          gcp_accuracy_m:
            type: number
            exclusiveMinimum: 0
            $ref: '#/$defs/finite'
            description: a GCP further than this from its surveyed position after
              the fit is an outlier of the robust similarity (reported, not used)
            default: 0.5
          gcp_max_reprojection_px:
            type: number
            exclusiveMinimum: 0
            $ref: '#/$defs/finite'
            description: GCP observations reprojecting worse than this after triangulation
              are dropped (a mis-clicked marker) [px]
            default: 4.0
  tiles:
    type: object
    additionalProperties: false
    properties:
      enabled:
        type: boolean
        description: 'split the mesh into per-building tiles (false: one tile holding
          every face)'
        default: true
      cell_size:
        type: number
        exclusiveMinimum: 0
        $ref: '#/$defs/finite'
        description: edge of the raster cells of the ground model and the footprints;
          it grows by itself where the mesh would need more than 25 million cells
        default: 0.5
      ground:
        type: string
        enum:
        - csf
        - opening
        description: 'ground model: csf, the cloth simulation filter (Zhang et al.
          2016, as CloudCompare has it) on the mesh''s points, follows slopes and
          embankments; opening, a grey opening of the lowest heights with a window
          of ground_window (level ground only: it cuts slopes and banks into raised
          terraces)'
        default: csf
      ground_window:
        type: number
        exclusiveMinimum: 0
        $ref: '#/$defs/finite'
        description: 'ground opening: the ground is a grey opening of the lowest heights
          with a window this wide: it must be wider than the widest building (courtyards
          aside)'
        default: 60.0
      csf_cloth_resolution:
        type: number
        minimum: 0.05
        maximum: 20
        $ref: '#/$defs/finite'
        description: 'ground csf: spacing of the cloth''s particles (about 2 x the
          points'' spacing or coarser; coarser bridges wider buildings, finer follows
          sharper banks) [m]'
        default: 1.0
      csf_rigidness:
        type: integer
        enum:
        - 1
        - 2
        - 3
        minimum: 1
        maximum: 3
        description: 'ground csf: stiffness of the cloth: 1 steep slopes, 2 terraced
          or gently sloping ground, 3 flat ground'
        default: 2
      csf_class_threshold:
        type: number
        minimum: 0.01
        maximum: 10
        $ref: '#/$defs/finite'
        description: 'ground csf: points within this of the settled cloth are ground
          [m]'
        default: 0.5
      csf_iterations:
        type: integer
        minimum: 10
        maximum: 5000
        description: 'ground csf: cloth simulation steps [iterations]'
        default: 500
      csf_slope_smooth:
        type: boolean
        description: 'ground csf: post-process the cloth on steep slopes (CSF''s bSloopSmooth)'
        default: true
      min_height:
        type: number
        minimum: 0
        $ref: '#/$defs/finite'
        description: faces whose centroid is at least this high above the ground are
          raised (cars and garden walls stay below it) [m]
        default: 2.0
      gap:
        type: number
        minimum: 0
        $ref: '#/$defs/finite'
        description: raised parts closer than this are one component
        default: 1.0
      min_footprint_area:
        type: number
        minimum: 0
        $ref: '#/$defs/finite'
        description: components whose footprint covers at least this are buildings;
          the raised faces of smaller ones (trees, cars, sheds) are in no tile [m²]
        default: 30.0
      min_wall_height:
        type: number
        minimum: 0
        $ref: '#/$defs/finite'
        description: 'and, when this is above 0, walls: steep faces (over 60° from
          horizontal) on or beside the footprint of at least this area per metre of
          its raster outline.  Off by default: reconstructed houses have 0-1.8 (the
          tiny preset''s walls are trimmed away entirely), the raised terrain of the
          Brighton park 0.07-0.1; 0.2 keeps such terrain out where walls are seen'
        default: 0.0
      vegetation_exg:
        type: number
        minimum: -2
        maximum: 2
        $ref: '#/$defs/finite'
        description: 'with vertex colours (``rooftops reconstruct`` writes them):
          a face is green where the excess-green index 2g - r - b of its colour''s
          chromaticity (r + g + b = 1) is at least this; grey and white roofs have
          about 0, red and brown ones less (brown 150/100/60: -0.03), lit grass and
          leaves more (0.02-0.1 is the sensible range)'
        default: 0.06
      max_vegetation_share:
        type: number
        minimum: 0
        maximum: 1
        $ref: '#/$defs/finite'
        description: a candidate whose raised faces are green on more than this share
          of their area is vegetation (trees, a grassed mound or embankment), no building;
          1 keeps green candidates, a mossy or green roof may need 0.8 or so
        default: 0.5
      margin:
        type: number
        minimum: 0
        $ref: '#/$defs/finite'
        description: 'every face within this of a building''s footprint joins the
          tile of the nearest building: a ring of ground for the segmentation to find
          the ground'
        default: 4.0
      remesh:
        type: boolean
        description: 'with the dense points (``rooftops tiles --points``; the workflow
          passes the reconstruction''s fused.ply): every building''s tile is meshed
          again from its own points at full density, the scene mesh (decimated to
          reconstruct.mesh.target_faces) only finds the footprints; false, or without
          points: the tiles are cut from the scene mesh'
        default: true
      mesh_edge:
        type: number
        minimum: 0
        $ref: '#/$defs/finite'
        description: 'target edge length of the tiles'' meshes from the points; 0:
          three times the sampling distance of the points (the square root of the
          surface area per point: the fusion voxel or the depth maps'' ground sample
          distance, whichever is coarser), so the density follows the flight'
        default: 0.0
      max_tile_faces:
        type: integer
        minimum: 1000
        description: 'a tile''s mesh from the points has at most about this many faces:
          its edge grows where a large building would need more (the memory and time
          of one segmentation job)'
        default: 1000000
      render:
        type: boolean
        description: write tiles.png, the mesh coloured by tile
        default: true
  segment:
    type: object
    additionalProperties: false
    properties:
      seed:
        type: integer
        minimum: 0
        description: random seed (K-means)
        default: 0
      up:
        type: string
        enum:
        - z
        - y
        description: up axis of the input mesh
        default: z
      intake:
        description: mesh clean-up
        type: object
        additionalProperties: false
        properties:
          merge_tolerance:
            type: number
            minimum: 0
            maximum: 1
            $ref: '#/$defs/finite'
            description: vertices closer than this factor times the median edge length
              are merged
            default: 1.0e-06
          min_face_area:
            type: number
            minimum: 0
            maximum: 1
            $ref: '#/$defs/finite'
            description: faces whose area is below this factor times the median face
              area are dropped
            default: 1.0e-10
      denoise:
        description: normal filtering of noisy meshes
        type: object
        additionalProperties: false
        properties:
          mode:
            type: string
            enum:
            - auto
            - 'on'
            - 'off'
            description: '"auto": filter only meshes whose median dihedral angle exceeds
              ``auto_threshold_deg`` (noisy photogrammetric meshes); "on" / "off"
              force it.'
            default: auto
          auto_threshold_deg:
            type: number
            minimum: 0
            maximum: 180
            $ref: '#/$defs/finite'
            description: median dihedral angle above which "auto" filters the normals
              [deg]
            default: 6.0
          normal_error_deg:
            type: number
            exclusiveMinimum: 0
            maximum: 45
            $ref: '#/$defs/finite'
            description: the plane patches of the robust normals are as wide as a
              plane fit needs to have this normal error at the mesh's measured vertex
              noise and density (radius sqrt(2 sigma / (error sqrt(pi rho))), sigma
              the noise, rho vertices per m²) [deg]
            default: 1.5
          min_patch_radius_factor:
            type: number
            exclusiveMinimum: 0
            $ref: '#/$defs/finite'
            description: the patch radius is at least this, x median edge length
            default: 1.5
          max_patch_radius_factor:
            type: number
            exclusiveMinimum: 0
            $ref: '#/$defs/finite'
            description: the patch radius is at most this, x median edge length (a
              ceiling on the cost on very noisy meshes)
            default: 4.0
          patch_spacing_factor:
            type: number
            minimum: 0
            maximum: 1
            $ref: '#/$defs/finite'
            description: 'the plane patches are centred on one vertex per cell of
              a grid of this x the patch radius (0: a patch per vertex, the cost growing
              with the patch''s area on noisy meshes)'
            default: 0.5
          normal_iterations:
            type: integer
            minimum: 0
            description: bilateral normal filtering iterations after the patch normals
            default: 5
          sigma_spatial:
            type: number
            exclusiveMinimum: 0
            $ref: '#/$defs/finite'
            description: spatial Gaussian width, as a factor of the median edge length
            default: 2.0
          sigma_normal:
            type: number
            exclusiveMinimum: 0
            $ref: '#/$defs/finite'
            description: range Gaussian width on normal differences (|n_i - n_j|,
              0..2)
            default: 0.2
          propagation_passes:
            type: integer
            minimum: 0
            description: 'passes in which a face that lies off its patch''s plane
              and whose own normal contradicts it takes a neighbour face''s better-fitting
              patch (0: none)'
            default: 3
          propagation_sigmas:
            type: number
            exclusiveMinimum: 0
            $ref: '#/$defs/finite'
            description: a face's own normal contradicts its patch beyond this many
              of its normal errors (sigma sqrt(sum |e|²) / 2A at the measured vertex
              noise sigma, at least the median face's)
            default: 3.0
      sharp:
        description: sharp edges
        type: object
        additionalProperties: false
        properties:
          angle_deg:
            type: number
            minimum: 0
            maximum: 180
            $ref: '#/$defs/finite'
            description: an edge is sharp when the angle between its two face normals
              exceeds this [deg]
            default: 25.0
          enrich:
            type: boolean
            description: subdivide triangles whose three vertices are all sharp (ALGORITHM.md
              §1)
            default: true
      curvature:
        description: curvature tensors
        type: object
        additionalProperties: false
        properties:
          neighbourhood:
            type: string
            enum:
            - geodesic
            - ring
            description: '"geodesic" (faces reached within ``radius``) or "ring" (n-ring)'
            default: geodesic
          radius_factor:
            type: number
            exclusiveMinimum: 0
            $ref: '#/$defs/finite'
            description: geodesic radius as a factor of the median edge length
            default: 2.5
          rings:
            type: integer
            minimum: 1
            description: n for the ring neighbourhood
            default: 2
          include_sharp_edges:
            type: boolean
            description: 'include sharp edges in the tensor of the vertex classification.  Off
              by default: sharp edges bound regions by themselves, and leaving them
              out keeps planes next to a crease at curvature 0 instead of a band of
              "bent" vertices along every ridge.  The boundary curvature c_ij used
              in merging always includes them.'
            default: false
      classify:
        description: vertex classification (K-means)
        type: object
        additionalProperties: false
        properties:
          clusters:
            type: integer
            minimum: 1
            description: K of the K-means on (|K_min|, |K_max|)
            default: 5
          merge_tolerance:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: 'cluster regularisation: centres closer than this (in curvature
              x radius, dimensionless) are merged'
            default: 0.04
          n_init:
            type: integer
            minimum: 1
            description: K-means restarts (k-means++ seeding makes one enough on 2-D
              features)
            default: 1
          max_iter:
            type: integer
            minimum: 1
            description: K-means iterations at most
            default: 100
      grow:
        description: region growing
        type: object
        additionalProperties: false
        properties:
          max_normal_angle_deg:
            type: number
            minimum: 0
            maximum: 180
            $ref: '#/$defs/finite'
            description: a triangle joins a region only if its normal is within this
              angle of the seed triangle's normal (0 = the thesis's rule alone; see
              README) [deg]
            default: 15.0
          leftover_max_iterations:
            type: integer
            minimum: 0
            description: 'how unlabelled leftovers are assigned: to the neighbour
              region whose normal agrees best (they join across non-sharp edges first);
              at most this many passes'
            default: 1000
      merge:
        description: region merging
        type: object
        additionalProperties: false
        properties:
          threshold:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: stop when the smallest D_ij exceeds this (dimensionless,
              see README)
            default: 0.25
          target_regions:
            type: integer
            minimum: 0
            description: or when this many regions remain (0 = no target)
            default: 0
          small_area:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: 'S_ij reference area (mesh units squared): merges that absorb
              a region smaller than this are cheaper (the thesis used 1 % of the mesh
              area, which made the result depend on how much ground and how many neighbours
              a tile holds) [m²]'
            default: 10.0
          guard:
            type: boolean
            description: 'planarity guard: refuse merges of two regions whose plane
              normals differ by more than ``guard_angle_deg``, or whose merged plane''s
              RMS distance exceeds sqrt((guard_rms_factor x median edge)^2 + (guard_rms_ratio
              x the two regions'' own area-weighted RMS)^2) — the second term lets
              noisy meshes merge pieces of one plane'
            default: true
          guard_angle_deg:
            type: number
            minimum: 0
            maximum: 180
            $ref: '#/$defs/finite'
            description: 'planarity guard: largest angle between the plane normals
              of two merged regions [deg]'
            default: 12.0
          guard_rms_factor:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: 'planarity guard: RMS distance allowed on a clean mesh, x
              median edge length'
            default: 0.35
          guard_rms_ratio:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: 'planarity guard: RMS distance allowed, x the two regions''
              own area-weighted RMS'
            default: 1.5
          guard_min_faces:
            type: integer
            minimum: 0
            description: 'regions smaller than this many faces skip the guard''s angle
              and RMS tests (too small for a trustworthy plane) but must lie on the
              plane of the region they join, unless their robust plane is a well-determined
              small plane (``small_plane_normal_error_deg``): then the guard trusts
              it as it trusts a large one'
            default: 30
          min_region_faces:
            type: integer
            minimum: 0
            description: regions with fewer faces than this are merged into their
              best neighbour after the main merging, whatever their distance, unless
              they are a well-determined small plane (``small_plane_normal_error_deg``)
            default: 30
          small_plane_normal_error_deg:
            type: number
            minimum: 0
            maximum: 90
            $ref: '#/$defs/finite'
            description: 'a region of fewer than ``min_region_faces`` (or, in the
              rectification, ``guard_min_faces``) faces still counts as a plane when
              it covers ``split_min_area`` and its fitted normal''s standard error,
              noise / sqrt(faces x its smaller in-plane variance), is at most this:
              a 3 m² dormer slope of 18 faces on a coarse mesh (0 = off).  Judged
              on the region''s robust plane (its inliers), such a plane is also trusted
              by the guard and let stand by the width rule when at least ``min_width_factor``
              edges wide (sqrt(12 x that variance)) and not between the planes of
              two trusted neighbours (a crease''s bent faces) [deg]'
            default: 3.0
          min_width_factor:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: regions whose mean width (2 x area / perimeter) is below
              this factor x median edge length are slivers along creases and are merged
              the same way
            default: 2.0
          rectify_iterations:
            type: integer
            minimum: 0
            description: 'boundary rectification passes: boundary faces move to the
              adjacent planar region whose plane fits them better (0 disables)'
            default: 24
          planar_fraction:
            type: number
            minimum: 0
            maximum: 1
            $ref: '#/$defs/finite'
            description: a region is a plane model for rectification when this share
              of its area lies on its robust plane (normal within ``guard_angle_deg``,
              within 3 noise levels); a strip of a neighbour's faces along its border
              does not tilt that plane
            default: 0.8
          split_host_share:
            type: number
            minimum: 0
            maximum: 1
            $ref: '#/$defs/finite'
            description: 'a region whose robust plane holds this share of its area
              is a host that faces off that plane split from (two levels of a step:
              the larger holds about half)'
            default: 0.4
          split_sigmas:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: after rectification, connected faces of a plane region farther
              than this many noise levels from its plane become a region of their
              own (a dormer cheek, a step, an annex roof the merging took in); 0 disables
            default: 3.0
          split_min_area:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: '... when they cover at least this area (mesh units squared),
              at least ``guard_min_faces`` faces and ``min_width_factor`` edges of
              mean width [m²]'
            default: 1.0
          bent_sigmas:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: after rectification, a region whose plane's RMS exceeds this
              many noise levels (the median plane RMS of the regions of ``guard_min_faces``
              faces or more, at least ``bent_min_rms``) is parted into two planes
              when they fit it (two slopes a few degrees apart that grew into one
              region on a coarse noisy mesh); 0 disables
            default: 2.5
          bent_min_rms:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: the noise level of the bent-region test is at least this
              (clean meshes measure none)
            default: 0.01
          outlier_cost:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: rectification cost of keeping a face in a non-planar region
            default: 9.0
          smoothness:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: rectification cost per neighbour with another label
            default: 1.0
          rectify_sigma_factor:
            type: number
            exclusiveMinimum: 0
            $ref: '#/$defs/finite'
            description: floor of the rectification's distance unit, x median edge
              length
            default: 0.1
          rectify_normal_weight:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: weight of normal disagreement against distance in rectification
            default: 0.02
      roof:
        description: roof planes
        type: object
        additionalProperties: false
        properties:
          max_tilt_deg:
            type: number
            minimum: 0
            maximum: 90
            $ref: '#/$defs/finite'
            description: segments whose normal is within this of vertical (and that
              face up) are roof candidates [deg]
            default: 80.0
          min_area:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: roof planes are at least this large (a dormer cheek is 2-3
              m²; smaller segments are noise, chimney sides or clutter)
            default: 1.0
          min_area_edge_factor:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: 'and at least this factor times the squared median edge length
              (about 2.3 triangles of median size per unit: 20 is about 46 triangles)
              ... [x median edge length²]'
            default: 20.0
          small_plane_normal_error_deg:
            type: number
            minimum: 0
            maximum: 90
            $ref: '#/$defs/finite'
            description: '... or, smaller, a well-determined plane: the test of merge.small_plane_normal_error_deg
              with this bound (a 2.8 m² dormer slope of 7-9 faces at 52 cm edges;
              0 = off)'
            default: 3.0
          ground_max_height:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: 'ground: near-horizontal segments whose lowest point is within
              this of the lowest point of the segments of at least ``min_area`` (a
              spike below the ground does not count)'
            default: 1.0
          ground_max_tilt_deg:
            type: number
            minimum: 0
            maximum: 90
            $ref: '#/$defs/finite'
            description: ground segments are at most this far from horizontal [deg]
            default: 10.0
          min_width:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: 'roof planes'' footprints are at least this wide on average
              (2 x area / perimeter of the plane projected on the ground, in mesh
              units: metres), which keeps parapet caps, wall tops and a parapet''s
              inner wall fitted with its cap as a steep plane out'
            default: 0.5
          release_angle_deg:
            type: number
            minimum: 0
            maximum: 180
            $ref: '#/$defs/finite'
            description: 'before the rules: faces of a segment with a dominant plane
              that face more than this away from it and lie off it (``release_sigmas``)
              leave it as segments of their own (a dormer''s wall strip taken in by
              its roof slope; 0 = off) [deg]'
            default: 30.0
          release_sigmas:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: '... farther than this many noise levels (the robust noise
              level of the mesh''s segments, with a floor of a tenth of the median
              edge)'
            default: 3.0
          max_normal_spread_deg:
            type: number
            minimum: 0
            maximum: 90
            $ref: '#/$defs/finite'
            description: 'and their (filtered) face normals agree with the plane:
              the area-weighted median angle between them is at most this (a few degrees
              on a noisy plane, 45 for two perpendicular walls in one segment, more
              in a tree crown)'
            default: 20.0
          max_rms_sigmas:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: 'and they are planes: RMS distance of their faces at most
              this many noise levels (the robust noise level of the mesh''s segments;
              a tree crown''s facets lie metres off any plane) ...'
            default: 20.0
          max_rms_factor:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: '... or this factor x median edge length, whichever is larger'
            default: 0.25
          max_rms:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: '... and never above this: no roof plane is rougher (a tree
              crown is) [m]'
            default: 0.3
          min_height_above_ground:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: 'and their mean height is at least this above the ground
              (mesh units: metres; the roofs of cars in a reconstructed scene stay
              below it) ...'
            default: 2.0
          vehicle_max_area:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: '... a rule only for candidates smaller than this (a vehicle''s
              roof: a pickup is 5.5 x 2 m, 11 m², a car''s roof 2-4 m², the synthetic
              cars'' box tops 7.9 m²); larger ones need only be ``ground_max_height``
              above the ground (a 20 m² annex roof 1.45 m up, Fürth DEBY_LOD2_2870516)'
            default: 15.0
          isolated_max_area:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: a roof candidate smaller than this must share at least ``min_carrier_contact``
              of its border with walls or other roof candidates (the planar bits of
              a tree crown are bordered by the crown) [m²]
            default: 50.0
          min_carrier_contact:
            type: number
            minimum: 0
            maximum: 1
            $ref: '#/$defs/finite'
            description: share of the border of a small roof candidate on walls or
              other roof candidates
            default: 0.25
          join_angle_deg:
            type: number
            minimum: 0
            maximum: 180
            $ref: '#/$defs/finite'
            description: adjacent roof segments are one plane when their normals differ
              by at most this [deg]
            default: 4.0
          join_error_sigmas:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: '... or by at most this many standard errors of the two normals
              (``normal_error_deg``, combined), never more than ``join_max_angle_deg``:
              the two halves of a 7 m² dormer slope at 28 cm edges and 3 cm noise,
              22 and 26 faces, fitted 9.5° apart (3D BAG 0503100000031927); 0 turns
              this off'
            default: 3.0
          join_max_angle_deg:
            type: number
            minimum: 0
            maximum: 180
            $ref: '#/$defs/finite'
            description: the most that ``join_error_sigmas`` lets two joined normals
              differ [deg]
            default: 15.0
          join_step_sigmas:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: '... unless their joint fit implies a step between them of
              more than this many noise levels (robust: see rooftops.roofs.planes.noise_level):
              a lower annex, one level of a stepped flat roof'
            default: 4.0
          join_step_factor:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: '... or of this factor x median edge length, whichever is
              larger'
            default: 0.5
          object_max_area:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: 'roof objects (chimneys, tanks, antennas): raised parts bounded
              only by roof planes, of at most this total surface area [m²]'
            default: 30.0
          outline_tolerance_factor:
            type: number
            minimum: 0
            $ref: '#/$defs/finite'
            description: roof-plane outlines are simplified (Douglas-Peucker) with
              this factor x median edge length
            default: 1.5
          flat_slope_deg:
            type: number
            minimum: 0
            maximum: 90
            $ref: '#/$defs/finite'
            description: planes within this of horizontal count as flat (slope 0)
              for the roof type [deg]
            default: 5.0
          type_angle_tolerance_deg:
            type: number
            minimum: 0
            maximum: 180
            $ref: '#/$defs/finite'
            description: aspects / slopes within this count as the same direction
              / pitch for the roof type [deg]
            default: 15.0
          north_deg:
            type: number
            minimum: -360
            maximum: 360
            $ref: '#/$defs/finite'
            description: 'clockwise angle from the +y axis of the input to north (0:
              +y is north) [deg]'
            default: 0.0
      render:
        description: images of the result
        type: object
        additionalProperties: false
        properties:
          enabled:
            type: boolean
            description: write segments.png and roofs.png
            default: true
          width:
            type: integer
            minimum: 1
            maximum: 8192
            description: image width [px]
            default: 1200
          height:
            type: integer
            minimum: 1
            maximum: 8192
            description: image height [px]
            default: 900
          azimuth_deg:
            type: number
            minimum: -360
            maximum: 360
            $ref: '#/$defs/finite'
            description: 'viewing direction: azimuth clockwise from north [deg]'
            default: 210.0
          elevation_deg:
            type: number
            minimum: -90
            maximum: 90
            $ref: '#/$defs/finite'
            description: 'viewing direction: elevation above the horizon [deg]'
            default: 35.0
          fov_deg:
            type: number
            exclusiveMinimum: 0
            exclusiveMaximum: 180
            $ref: '#/$defs/finite'
            description: vertical field of view of the pinhole camera [deg]
            default: 30.0
  evaluate:
    type: object
    additionalProperties: false
    properties:
      overlap:
        type: number
        exclusiveMinimum: 0
        maximum: 1
        $ref: '#/$defs/finite'
        description: 'a true and a predicted plane match when their overlap is at
          least this share of the area of each (ISPRS benchmark: 0.5)'
        default: 0.5
      relation:
        type: number
        exclusiveMinimum: 0
        maximum: 1
        $ref: '#/$defs/finite'
        description: overlaps of at least this share of either plane's area relate
          two planes (for the 1:M, N:1, N:M counts)
        default: 0.1
      large_plane_area:
        type: number
        minimum: 0
        $ref: '#/$defs/finite'
        description: planes above this area are also scored separately [m²]
        default: 10.0
      transfer_max_distance:
        type: number
        minimum: 0
        $ref: '#/$defs/finite'
        description: labels of a different mesh transfer to faces at most this far
          (mesh units) from it; farther faces count as not roof
        default: 0.5
      label_property:
        type: string
        description: name of the integer face property of a labelled PLY
        default: gt_plane
