# Per-plane scores of a dataset's roof planes against its ground truth (`rooftops evaluate`):
# the synthetic datasets' exact labels (brought into the reconstruction's frame by its report),
# or the labels of the sample sheet.


rule evaluate:
    input:
        unpack(labels_input),
        roofs="results/{dataset}/roofs.json",
        segments="results/{dataset}/segments.ply",
    output:
        json="results/{dataset}/evaluation.json",
        md="results/{dataset}/evaluation.md",
        picture=report("results/{dataset}/evaluation.png", caption="../report/evaluation.rst", category="Evaluation", labels={"dataset": "{dataset}"}),
    params:
        rooftops=ROOFTOPS,
        labels=labels_path,
        config_file=section_config_file("evaluate"),
        settings=config["evaluate"],  # a changed section re-runs the rule (params trigger)
    log:
        "logs/evaluate/{dataset}.log",
    benchmark:
        "results/benchmarks/evaluate/{dataset}.tsv"
    conda:
        "../envs/rooftops.yaml"
    resources:
        mem_mb=2000,
        runtime=10,
    shell:
        "{params.rooftops} evaluate results/{wildcards.dataset} --labels {params.labels}"
        " --config {params.config_file} > {log} 2>&1"
