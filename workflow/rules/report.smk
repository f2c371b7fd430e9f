# The accuracy report across datasets (`rooftops summary`): the thesis's count table,
# per-plane scores, reconstruction figures, timings per stage, pictures and plots.
# After a failed run (e.g. with --keep-going) the onerror handler of the Snakefile
# writes the same summary with the failed datasets marked.
# The manifest (common.smk: manifest(), resolved by workflow/scripts/summary.py) lists per dataset
# its results and its stages with the log and benchmark files of their rules (LOG, BENCHMARK):
# `rooftops summary` itself knows no rule names.


rule summary:
    input:
        [path for name in DATASETS for path in dataset_outputs(name)],
    output:
        md="results/summary/accuracy.md",
        html=report("results/summary/accuracy.html", caption="../report/summary.rst", category="Summary"),
        json="results/summary/summary.json",
        plot=report("results/summary/accuracy.png", caption="../report/accuracy_plot.rst", category="Summary"),
        times=report("results/summary/time_per_stage.png", caption="../report/time_plot.rst", category="Summary"),
        manifest="results/summary/manifest.json",
    params:
        manifest=manifest(),
    log:
        "logs/summary.log",
    conda:
        "../envs/rooftops.yaml"
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/summary.py"
