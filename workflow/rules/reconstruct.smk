# Photogrammetry: an image folder -> cameras -> depth maps -> dense points + mesh (`rooftops reconstruct`).
# The command resumes its own finished stages (sparse, dense, mesh) inside the run folder.


rule reconstruct:
    input:
        unpack(images_input),
        config_file=section_config("reconstruct"),
    output:
        mesh="results/{dataset}/reconstruct/mesh/mesh.ply",
        points="results/{dataset}/reconstruct/mesh/fused.ply",
        report="results/{dataset}/reconstruct/reconstruction.json",
        md="results/{dataset}/reconstruct/reconstruction.md",
    params:
        rooftops=ROOFTOPS,
        args=reconstruct_args,
        settings=config["reconstruct"],  # a changed section re-runs the rule (params trigger)
    log:
        LOG["reconstruct"],
    benchmark:
        BENCHMARK["reconstruct"]
    threads: 2
    conda:
        "../envs/rooftops.yaml"
    resources:
        mem_mb=8000,
        runtime=120,
    shell:
        "{params.rooftops} reconstruct {params.args} -o results/{wildcards.dataset}/reconstruct"
        " --config {input.config_file} > {log} 2>&1"
