# Shared helpers: which datasets exist and where their meshes come from.
import sys
from pathlib import Path

import yaml

# the package's command, with the interpreter that runs this workflow
ROOFTOPS = f"{sys.executable} -m rooftops"


def synthetic_names():
    demo = config.get("demo", {})
    return [f"demo_{a}" for a in demo.get("archetypes", [])]


def mesh_of(wildcards):
    """Input mesh of a dataset: a given file, or a synthetic building."""
    meshes = config.get("meshes", {}) or {}
    if wildcards.dataset in meshes:
        return meshes[wildcards.dataset]
    return f"resources/synthetic/{wildcards.dataset}.ply"


def all_outputs():
    """Roof planes of every dataset; evaluations where ground truth exists (synthetic
    ones); the count comparison where counts exist."""
    names = synthetic_names() + list((config.get("meshes") or {}).keys())
    out = expand("results/{dataset}/roofs.json", dataset=names)
    out += expand("results/{dataset}/evaluation.json", dataset=synthetic_names())
    if counted_names():
        out.append("results/counts/evaluation.md")
    out += expand("resources/datasets/{name}", name=config.get("datasets") or [])
    return out


def counts_csv():
    """The manual counts: the configured CSV, or the demo datasets' exact counts."""
    return config.get("manual_counts") or "resources/synthetic/counts.csv"


def counted_names():
    """Datasets the count comparison covers."""
    if config.get("manual_counts"):
        return list((config.get("meshes") or {}).keys())
    return synthetic_names()


def section_config_file(section):
    """One section of the configuration, written once per run for `rooftops ... --config`."""
    path = Path(f".snakemake/rooftops_{section}_config.yaml")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump({section: config.get(section, {})}))
    return str(path)
