# JSON Schema of one row of the sample sheet (config: samples), e.g. config/datasets.tsv:
# tab-separated, '#' starts a comment, read as strings (pandas) and checked by snakemake.utils.validate
# in workflow/rules/common.smk.  Empty cells are absent keys; manual_planes is converted to an
# integer before the check.
$schema: https://json-schema.org/draft/2020-12/schema
description: one dataset of the rooftops sample sheet
type: object
additionalProperties: false
required: [name]
properties:
  name:
    type: string
    pattern: "^[A-Za-z0-9][A-Za-z0-9_.-]*$"
    description: dataset name, used as results/<name>/ (letters, digits, _ . -)
  images:
    type: string
    description: folder of the dataset's images
  mesh:
    type: string
    description: a ready building / scene mesh; reconstruction is skipped
  rig:
    type: string
    description: COLMAP rig configuration (JSON) of the images
  gcp:
    type: string
    description: >-
      ground control points of the images (OpenDroneMap's gcp_list.txt format: the CRS on the first line,
      then geo_x geo_y geo_z pixel_x pixel_y image_name per observation); empty: a gcp_list.txt in the
      images folder or its parent, if any
  manual_planes:
    type: integer
    minimum: 0
    description: manually counted roof planes
  labels:
    type: string
    description: ground-truth PLY with an integer face property (evaluate.label_property)
oneOf:
  - required: [images]
    not: {required: [mesh]}
  - required: [mesh]
    not: {required: [images]}
