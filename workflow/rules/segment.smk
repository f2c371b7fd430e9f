# A dataset's mesh (and dense points) -> per-building tiles (checkpoint; each meshed again from its points at full density) -> roof planes of each tile as
# independent jobs (`rooftops segment`) -> joined roof planes of the dataset (`rooftops join`).


checkpoint tiles:
    input:
        unpack(tiles_input),
        config_file=section_config("tiles"),
    output:
        directory("results/{dataset}/tiles"),
    params:
        rooftops=ROOFTOPS,
        settings=config["tiles"],  # a changed section re-runs the rule (params trigger)
        points=lambda wildcards, input: f"--points {input.points}" if "points" in input.keys() else "",
    log:
        LOG["tiles"],
    benchmark:
        BENCHMARK["tiles"]
    threads: 2
    conda:
        "../envs/rooftops.yaml"
    resources:
        mem_mb=8000,
        runtime=60,
    shell:
        "{params.rooftops} tiles {input.mesh} {params.points} -o {output} --threads {threads}"
        " --config {input.config_file} > {log} 2>&1"


rule segment:
    input:
        mesh="results/{dataset}/tiles/{tile}.ply",
        config_file=section_config("segment"),
    output:
        ply="results/{dataset}/buildings/{tile}/segments.ply",
        json="results/{dataset}/buildings/{tile}/segments.json",
        roofs="results/{dataset}/buildings/{tile}/roofs.json",
        cityjson="results/{dataset}/buildings/{tile}/roofs.city.json",
        geojson="results/{dataset}/buildings/{tile}/roofs.geojson",
        pictures=multiext("results/{dataset}/buildings/{tile}/", "segments.png", "roofs.png"),
    params:
        rooftops=ROOFTOPS,
        settings=config["segment"],  # a changed section re-runs the rule (params trigger)
    log:
        LOG["segment"],
    benchmark:
        BENCHMARK["segment"]
    threads: 1
    conda:
        "../envs/rooftops.yaml"
    resources:
        mem_mb=4000,
        runtime=30,
    shell:
        "{params.rooftops} segment {input.mesh} -o results/{wildcards.dataset}/buildings/{wildcards.tile}"
        " --config {input.config_file} > {log} 2>&1"


rule join:
    """The dataset's roof planes: every tile's buildings in one mesh, roofs.json, CityJSON, GeoJSON."""
    input:
        unpack(join_input),
    output:
        ply="results/{dataset}/segments.ply",
        json="results/{dataset}/segments.json",
        roofs="results/{dataset}/roofs.json",
        buildings="results/{dataset}/buildings.json",
        cityjson="results/{dataset}/roofs.city.json",
        geojson="results/{dataset}/roofs.geojson",
        picture=report("results/{dataset}/roofs.png", caption="../report/roofs.rst", category="Roof planes", labels={"dataset": "{dataset}"}),
    params:
        rooftops=ROOFTOPS,
        args=join_args,
    log:
        LOG["join"],
    benchmark:
        BENCHMARK["join"]
    conda:
        "../envs/rooftops.yaml"
    resources:
        mem_mb=4000,
        runtime=20,
    shell:
        "{params.rooftops} join results/{wildcards.dataset}/tiles results/{wildcards.dataset}/buildings -o results/{wildcards.dataset}"
        " {params.args} > {log} 2>&1"
