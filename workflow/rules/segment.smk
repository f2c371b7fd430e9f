# Segmentation of one building mesh (`rooftops segment`).


rule segment:
    input:
        mesh=mesh_of,
    output:
        ply="results/{dataset}/segments.ply",
        json="results/{dataset}/segments.json",
    params:
        rooftops=ROOFTOPS,
        config_file=segment_config_file(),
    log:
        "logs/segment/{dataset}.log",
    benchmark:
        "results/benchmarks/segment/{dataset}.tsv"
    threads: 1
    conda:
        "../envs/rooftops.yaml"
    resources:
        mem_mb=4000,
    shell:
        "{params.rooftops} segment {input.mesh} -o results/{wildcards.dataset}"
        " --config {params.config_file} > {log} 2>&1"
