# rooftops workflow: UAV image folders (or meshes, or synthetic presets) -> cameras -> mesh
# -> per-building tiles -> roof planes -> evaluation -> results/summary/accuracy.{md,html}.
# Run: snakemake --cores 2    (config/config.yaml, checked by workflow/schemas/config.schema.yaml)
# Cluster: snakemake --profile workflow/profiles/slurm    (README: "Running on a cluster")
import json
import os
import subprocess
import sys

from snakemake.utils import min_version, validate

min_version("9.0")


configfile: "config/config.yaml"


validate(config, "workflow/schemas/config.schema.yaml")


report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/config.smk"
include: "workflow/rules/synthetic.smk"
include: "workflow/rules/reconstruct.smk"
include: "workflow/rules/segment.smk"
include: "workflow/rules/evaluate.smk"
include: "workflow/rules/report.smk"


rule all:
    input:
        all_outputs(),
    default_target: True


onsuccess:
    if Path("results/summary/accuracy.html").exists():
        print("rooftops: accuracy report in results/summary/accuracy.html and accuracy.md")


onerror:
    # the summary still lists every dataset, the failed ones marked with their log
    Path("results/summary").mkdir(parents=True, exist_ok=True)
    raw = Path("results/summary/manifest.raw.json")
    raw.write_text(json.dumps(manifest()))
    script = Path(workflow.basedir) / "workflow" / "scripts" / "summary.py"
    done = subprocess.run([sys.executable, str(script), str(raw), "results/summary"])
    raw.unlink()
    # dated back, so that the next run's summary rule sees them as stale and writes them again
    for path in Path("results/summary").iterdir():
        os.utime(path, (0, 0))
    if done.returncode == 0:
        print("rooftops: some jobs failed (see above and logs/); the summary marks them: results/summary/accuracy.md")
