# Synthetic building meshes with exact roof-plane labels (demo and tests).


rule synth_building:
    output:
        "resources/synthetic/demo_{archetype}.ply",
    params:
        rooftops=ROOFTOPS,
        faces=config["demo"]["faces"],
        seed=config["demo"]["seed"],
        noise=config["demo"]["noise"],
    log:
        "logs/synth_building/{archetype}.log",
    benchmark:
        "results/benchmarks/synth_building/{archetype}.tsv"
    conda:
        "../envs/rooftops.yaml"
    resources:
        mem_mb=2000,
    shell:
        "{params.rooftops} synth-building {wildcards.archetype} -o {output} --faces {params.faces}"
        " --seed {params.seed} --noise {params.noise} > {log} 2>&1"


rule synth_counts:
    input:
        expand("resources/synthetic/{dataset}.ply", dataset=synthetic_names()),
    output:
        "resources/synthetic/counts.csv",
    log:
        "logs/synth_building/counts.log",
    conda:
        "../envs/rooftops.yaml"
    script:
        "../scripts/truth_counts.py"


rule synth_dataset:
    """A rendered oblique UAV dataset (images, EXIF GPS, ground truth) of a preset,
    an archetype or a scene file of synthetic/presets (`rooftops synth`)."""
    output:
        directory("resources/datasets/{name}"),
    params:
        rooftops=ROOFTOPS,
        seed=config["demo"]["seed"],
    log:
        "logs/synth_dataset/{name}.log",
    benchmark:
        "results/benchmarks/synth_dataset/{name}.tsv"
    threads: 1
    conda:
        "../envs/rooftops.yaml"
    resources:
        mem_mb=4000,
    shell:
        "{params.rooftops} synth {wildcards.name} -o {output} --seed {params.seed} > {log} 2>&1"
