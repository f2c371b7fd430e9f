# A synthetic dataset's reconstruction against its truth (`rooftops evaluate-reconstruction`):
# camera and surface errors (truth.json / truth.md), and the true labelled scene in the
# reconstruction's frame (truth/scene.ply).
# Per-plane scores of a dataset's roof planes against its ground truth (`rooftops evaluate`):
# the synthetic datasets' exact labels (that truth/scene.ply), or the labels of the sample sheet.


rule evaluate_reconstruction:
    input:
        dataset="resources/datasets/{dataset}",
        report="results/{dataset}/reconstruct/reconstruction.json",
        mesh="results/{dataset}/reconstruct/mesh/mesh.ply",
    output:
        json="results/{dataset}/reconstruct/truth/truth.json",
        md="results/{dataset}/reconstruct/truth/truth.md",
        scene="results/{dataset}/reconstruct/truth/scene.ply",
    params:
        rooftops=ROOFTOPS,
    log:
        LOG["evaluate_reconstruction"],
    benchmark:
        BENCHMARK["evaluate_reconstruction"]
    conda:
        "../envs/rooftops.yaml"
    resources:
        mem_mb=4000,
        runtime=20,
    shell:
        "{params.rooftops} evaluate-reconstruction results/{wildcards.dataset}/reconstruct {input.dataset}"
        " -o results/{wildcards.dataset}/reconstruct/truth > {log} 2>&1"


rule evaluate:
    input:
        unpack(labels_input),
        roofs="results/{dataset}/roofs.json",
        segments="results/{dataset}/segments.ply",
        config_file=section_config("evaluate"),
    output:
        json="results/{dataset}/evaluation.json",
        md="results/{dataset}/evaluation.md",
        picture=report("results/{dataset}/evaluation.png", caption="../report/evaluation.rst", category="Evaluation", labels={"dataset": "{dataset}"}),
    params:
        rooftops=ROOFTOPS,
        labels=labels_path,
        settings=config["evaluate"],  # a changed section re-runs the rule (params trigger)
    log:
        LOG["evaluate"],
    benchmark:
        BENCHMARK["evaluate"]
    conda:
        "../envs/rooftops.yaml"
    resources:
        mem_mb=2000,
        runtime=10,
    shell:
        "{params.rooftops} evaluate results/{wildcards.dataset} --labels {params.labels}"
        " --config {input.config_file} > {log} 2>&1"
