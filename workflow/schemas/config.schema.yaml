# JSON Schema of config/config.yaml (generated: python -m rooftops.config).
$schema: https://json-schema.org/draft/2020-12/schema
description: rooftops workflow configuration
type: object
additionalProperties: false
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
          - hip
          - mansard
          - street
          - tiny
        uniqueItems: true
      images:
        type:
        - integer
        - 'null'
        minimum: 1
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
      seed:
        type: integer
        minimum: 0
      noise:
        type: number
        minimum: 0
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
        default: 0
      images:
        type: object
        additionalProperties: false
        properties:
          min_size:
            type: integer
            default: 200
          extensions:
            type: string
            default: .jpg,.jpeg,.png,.tif,.tiff
          rig:
            type:
            - string
            - 'null'
            default: null
          folder_rig:
            type: boolean
            default: false
      features:
        type: object
        additionalProperties: false
        properties:
          max_image_size:
            type: integer
            default: 1600
          max_num_features:
            type: integer
            default: 4096
          num_threads:
            type: integer
            default: 0
      matching:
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
            default: auto
          spatial_max_neighbors:
            type: integer
            default: 20
          spatial_max_distance:
            type: number
            default: 100.0
          sequential_overlap:
            type: integer
            default: 10
          exhaustive_max_images:
            type: integer
            default: 60
      mapping:
        type: object
        additionalProperties: false
        properties:
          mapper:
            type: string
            enum:
            - incremental
            - global
            default: incremental
          min_registered_fraction:
            type: number
            default: 0.5
          use_rig:
            type: boolean
            default: true
          refine_rig:
            type: boolean
            default: false
      dense:
        type: object
        additionalProperties: false
        properties:
          max_image_size:
            type: integer
            default: 800
          num_sources:
            type: integer
            default: 4
          block_size:
            type: integer
            default: 3
          num_disparities:
            type: integer
            default: 128
          min_consistent_views:
            type: integer
            default: 1
          consistency:
            type: number
            default: 0.01
          use_patch_match:
            type: boolean
            default: true
      mesh:
        type: object
        additionalProperties: false
        properties:
          voxel_size:
            type: number
            default: 0.05
          poisson_depth:
            type: integer
            default: 9
          density_quantile:
            type: number
            default: 0.05
          crop_margin:
            type: number
            default: 5.0
          max_hole_area:
            type: number
            default: 4.0
          target_faces:
            type: integer
            default: 200000
  tiles:
    type: object
    additionalProperties: false
    properties:
      enabled:
        type: boolean
        default: true
      cell_size:
        type: number
        default: 0.5
      ground_window:
        type: number
        default: 60.0
      min_height:
        type: number
        default: 2.0
      gap:
        type: number
        default: 1.0
      min_footprint_area:
        type: number
        default: 30.0
      min_wall_height:
        type: number
        default: 0.0
      margin:
        type: number
        default: 4.0
      render:
        type: boolean
        default: true
  segment:
    type: object
    additionalProperties: false
    properties:
      seed:
        type: integer
        default: 0
      up:
        type: string
        enum:
        - z
        - y
        default: z
      intake:
        type: object
        additionalProperties: false
        properties:
          merge_tolerance:
            type: number
            default: 1.0e-06
          min_face_area:
            type: number
            default: 1.0e-10
      denoise:
        type: object
        additionalProperties: false
        properties:
          mode:
            type: string
            enum:
            - auto
            - 'on'
            - 'off'
            default: auto
          auto_threshold_deg:
            type: number
            default: 6.0
          patch_radius_factor:
            type: number
            default: 4.0
          normal_iterations:
            type: integer
            default: 5
          sigma_spatial:
            type: number
            default: 2.0
          sigma_normal:
            type: number
            default: 0.2
      sharp:
        type: object
        additionalProperties: false
        properties:
          angle_deg:
            type: number
            default: 25.0
          enrich:
            type: boolean
            default: true
      curvature:
        type: object
        additionalProperties: false
        properties:
          neighbourhood:
            type: string
            enum:
            - geodesic
            - ring
            default: geodesic
          radius_factor:
            type: number
            default: 2.5
          rings:
            type: integer
            default: 2
          include_sharp_edges:
            type: boolean
            default: false
      classify:
        type: object
        additionalProperties: false
        properties:
          clusters:
            type: integer
            default: 5
          merge_tolerance:
            type: number
            default: 0.04
          n_init:
            type: integer
            default: 1
          max_iter:
            type: integer
            default: 100
      grow:
        type: object
        additionalProperties: false
        properties:
          max_normal_angle_deg:
            type: number
            default: 15.0
          leftover_max_iterations:
            type: integer
            default: 1000
      merge:
        type: object
        additionalProperties: false
        properties:
          threshold:
            type: number
            default: 0.25
          target_regions:
            type: integer
            default: 0
          small_area_fraction:
            type: number
            default: 0.01
          guard:
            type: boolean
            default: true
          guard_angle_deg:
            type: number
            default: 12.0
          guard_rms_factor:
            type: number
            default: 0.35
          guard_rms_ratio:
            type: number
            default: 1.5
          guard_min_faces:
            type: integer
            default: 30
          min_region_faces:
            type: integer
            default: 30
          min_width_factor:
            type: number
            default: 2.0
          rectify_iterations:
            type: integer
            default: 24
          planar_fraction:
            type: number
            default: 0.8
          outlier_cost:
            type: number
            default: 9.0
          smoothness:
            type: number
            default: 1.0
          rectify_sigma_factor:
            type: number
            default: 0.1
          rectify_normal_weight:
            type: number
            default: 0.02
      roof:
        type: object
        additionalProperties: false
        properties:
          max_tilt_deg:
            type: number
            default: 80.0
          min_area_fraction:
            type: number
            default: 0.005
          min_area_edge_factor:
            type: number
            default: 20.0
          ground_height_fraction:
            type: number
            default: 0.05
          ground_max_tilt_deg:
            type: number
            default: 10.0
          min_width:
            type: number
            default: 0.5
          max_normal_spread_deg:
            type: number
            default: 30.0
          min_height_above_ground:
            type: number
            default: 2.0
          isolated_max_area_fraction:
            type: number
            default: 0.1
          min_carrier_contact:
            type: number
            default: 0.25
          join_angle_deg:
            type: number
            default: 4.0
          join_rms_factor:
            type: number
            default: 0.5
          object_max_area_fraction:
            type: number
            default: 0.1
          outline_tolerance_factor:
            type: number
            default: 1.5
          flat_slope_deg:
            type: number
            default: 5.0
          type_angle_tolerance_deg:
            type: number
            default: 15.0
          north_deg:
            type: number
            default: 0.0
      render:
        type: object
        additionalProperties: false
        properties:
          enabled:
            type: boolean
            default: true
          width:
            type: integer
            default: 1200
          height:
            type: integer
            default: 900
          azimuth_deg:
            type: number
            default: 210.0
          elevation_deg:
            type: number
            default: 35.0
          fov_deg:
            type: number
            default: 30.0
  evaluate:
    type: object
    additionalProperties: false
    properties:
      overlap:
        type: number
        default: 0.5
      relation:
        type: number
        default: 0.1
      large_plane_area:
        type: number
        default: 10.0
      transfer_max_distance:
        type: number
        default: 0.5
      label_property:
        type: string
        default: gt_plane
