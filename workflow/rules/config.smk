# The configuration sections the rooftops commands read, as files (`--config results/config/SECTION.yaml`):
# written by a job, not while the workflow is parsed.  A changed section writes its file again
# (params trigger), so the rules reading it re-run.


rule section_config:
    """One section of the configuration as a file; a changed section writes it again, so the rules reading it re-run."""
    output:
        "results/config/{section}.yaml",
    params:
        text=section_text,
    log:
        "logs/section_config/{section}.log",
    localrule: True
    run:
        Path(output[0]).write_text(params.text)
        Path(log[0]).write_text(f"{output[0]}: section {wildcards.section!r} of the configuration\n")
