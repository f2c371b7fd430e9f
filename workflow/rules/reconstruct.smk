# Photogrammetry: an image folder -> cameras -> depth maps -> mesh (`rooftops reconstruct`).
# The command resumes its own finished stages (sparse, dense, mesh) inside the run folder.


rule reconstruct:
    input:
        unpack(images_input),
    output:
        mesh="results/{dataset}/reconstruct/mesh/mesh.ply",
        report="results/{dataset}/reconstruct/reconstruction.json",
        md="results/{dataset}/reconstruct/reconstruction.md",
    params:
        rooftops=ROOFTOPS,
        args=reconstruct_args,
        config_file=section_config_file("reconstruct"),
        settings=config["reconstruct"],  # a changed section re-runs the rule (params trigger)
    log:
        "logs/reconstruct/{dataset}.log",
    benchmark:
        "results/benchmarks/reconstruct/{dataset}.tsv"
    threads: 2
    conda:
        "../envs/rooftops.yaml"
    resources:
        mem_mb=8000,
        runtime=120,
    shell:
        "{params.rooftops} reconstruct {params.args} -o results/{wildcards.dataset}/reconstruct"
        " --config {params.config_file} > {log} 2>&1"
