# Synthetic data with exact ground truth: rendered oblique UAV datasets of the
# presets (`rooftops synth`) and building meshes without images (`rooftops synth-building`).


rule synth_dataset:
    """A rendered oblique UAV dataset (images with EXIF GPS, cameras, labelled scene)."""
    output:
        directory("resources/datasets/{dataset}"),
    params:
        rooftops=ROOFTOPS,
        args=synth_args,
    log:
        LOG["synth_dataset"],
    benchmark:
        BENCHMARK["synth_dataset"]
    threads: 1
    conda:
        "../envs/rooftops.yaml"
    resources:
        mem_mb=4000,
        runtime=30,
    shell:
        "{params.rooftops} synth {wildcards.dataset} -o {output} {params.args} > {log} 2>&1"


rule synth_building:
    """A synthetic building mesh with its roof-plane labels (face property gt_plane)."""
    output:
        "resources/synthetic/building_{archetype}.ply",
    params:
        rooftops=ROOFTOPS,
        faces=config["buildings"]["faces"],
        seed=config["buildings"]["seed"],
        noise=config["buildings"]["noise"],
    log:
        LOG["synth_building"],
    benchmark:
        BENCHMARK["synth_building"]
    conda:
        "../envs/rooftops.yaml"
    resources:
        mem_mb=2000,
        runtime=10,
    shell:
        "{params.rooftops} synth-building {wildcards.archetype} -o {output} --faces {params.faces}"
        " --seed {params.seed} --noise {params.noise} > {log} 2>&1"
