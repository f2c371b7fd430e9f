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
