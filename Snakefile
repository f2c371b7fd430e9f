# rooftops workflow: building meshes -> planar segments and roof planes.
# Run: snakemake --cores 2   (configuration: config/config.yaml, checked by config/schema.yaml)
from snakemake.utils import min_version, validate

min_version("9.0")


configfile: "config/config.yaml"


validate(config, "config/schema.yaml")


include: "workflow/rules/common.smk"
include: "workflow/rules/synthetic.smk"
include: "workflow/rules/segment.smk"


rule all:
    input:
        all_outputs(),
    default_target: True
