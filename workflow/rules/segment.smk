# Segmentation of one building mesh into roof planes (`rooftops segment`),
# and its scores against ground truth where the dataset has labels (`rooftops evaluate`).


rule segment:
    input:
        mesh=mesh_of,
    output:
        ply="results/{dataset}/segments.ply",
        json="results/{dataset}/segments.json",
        roofs="results/{dataset}/roofs.json",
        cityjson="results/{dataset}/roofs.city.json",
        geojson="results/{dataset}/roofs.geojson",
        pictures=multiext("results/{dataset}/", "segments.png", "roofs.png"),
    params:
        rooftops=ROOFTOPS,
        config_file=section_config_file("segment"),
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


rule evaluate_labels:
    input:
        roofs="results/{dataset}/roofs.json",
        labels="resources/synthetic/{dataset}.ply",
    output:
        json="results/{dataset}/evaluation.json",
        md="results/{dataset}/evaluation.md",
        picture="results/{dataset}/evaluation.png",
    params:
        rooftops=ROOFTOPS,
        config_file=section_config_file("evaluate"),
    log:
        "logs/evaluate/{dataset}.log",
    conda:
        "../envs/rooftops.yaml"
    resources:
        mem_mb=2000,
    shell:
        "{params.rooftops} evaluate results/{wildcards.dataset} --labels {input.labels}"
        " --config {params.config_file} > {log} 2>&1"


rule evaluate_counts:
    input:
        roofs=expand("results/{dataset}/roofs.json", dataset=counted_names()),
        counts=counts_csv(),
    output:
        json="results/counts/evaluation.json",
        md="results/counts/evaluation.md",
    params:
        rooftops=ROOFTOPS,
    log:
        "logs/evaluate/counts.log",
    conda:
        "../envs/rooftops.yaml"
    shell:
        "{params.rooftops} evaluate results --counts {input.counts} -o results/counts > {log} 2>&1"
