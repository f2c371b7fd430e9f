# Shared definitions: the datasets of the configuration, where each one's inputs
# come from, and small helpers of the rules.  No processing happens here.
import csv
import json
import re
import sys
from pathlib import Path

import jsonschema
import yaml
from snakemake.exceptions import WorkflowError

# the package's command: run by the interpreter that runs this workflow (the .venv of
# `make setup`), or by the rule's own environment with --software-deployment-method conda
_CONDA = any(str(m).lower().endswith("conda") for m in workflow.deployment_settings.deployment_method)
ROOFTOPS = "python -m rooftops" if _CONDA else f"{sys.executable} -m rooftops"
SAMPLES_SCHEMA = Path(workflow.basedir) / "workflow" / "schemas" / "samples.schema.yaml"


wildcard_constraints:
    dataset="[A-Za-z0-9][A-Za-z0-9_.-]*",
    tile="[A-Za-z0-9][A-Za-z0-9_.-]*",
    archetype="[a-z_]+",


def read_samples(path):
    """Rows of the sample sheet, checked: {name: {images|mesh, rig, manual_planes, labels}}."""
    sheet = Path(path)
    if not sheet.is_file():
        raise WorkflowError(f"config key 'samples': sample sheet {sheet} not found")
    schema = yaml.safe_load(SAMPLES_SCHEMA.read_text())
    rows = {}
    with open(sheet, newline="") as fh:
        reader = csv.DictReader(fh, delimiter="\t")
        if "name" not in (reader.fieldnames or []):
            raise WorkflowError(f"{sheet}: the header row needs a 'name' column (tab-separated; has: {reader.fieldnames})")
        for line, raw in enumerate(reader, start=2):
            row = {k.strip(): v.strip() for k, v in raw.items() if k and v and v.strip()}
            where = f"{sheet}, line {line}"
            if "manual_planes" in row:
                try:
                    row["manual_planes"] = int(row["manual_planes"])
                except ValueError:
                    raise WorkflowError(f"{where}, column 'manual_planes': {row['manual_planes']!r} is not a whole number") from None
            error = jsonschema.exceptions.best_match(jsonschema.Draft202012Validator(schema).iter_errors(row))
            if error is not None:
                column = f", column '{error.path[0]}'" if error.path else ""
                hint = " (give exactly one of the columns images and mesh)" if error.validator == "oneOf" else ""
                raise WorkflowError(f"{where}{column}: {error.message}{hint}")
            name = row.pop("name")
            if name in rows:
                raise WorkflowError(f"{where}: dataset name {name!r} is used twice")
            for column, want_dir in (("images", True), ("mesh", False), ("rig", False), ("labels", False)):
                if column in row and not (Path(row[column]).is_dir() if want_dir else Path(row[column]).is_file()):
                    kind = "folder" if want_dir else "file"
                    raise WorkflowError(f"{where} (dataset {name!r}), column '{column}': {kind} {row[column]} not found")
            row["kind"] = "images" if "images" in row else "mesh"
            rows[name] = row
    return rows


def configured_datasets():
    """Every dataset of the configuration: {name: record}, in a stable order."""
    out = {}
    for preset in config["synthetic"]["presets"]:
        out[preset] = {"kind": "synthetic", "archetype": preset, "images": f"resources/datasets/{preset}/images",
                       "labels": f"results/{preset}/reconstruct/truth/scene.ply"}
    for archetype in config["buildings"]["archetypes"]:
        mesh = f"resources/synthetic/building_{archetype}.ply"
        out[f"building_{archetype}"] = {"kind": "mesh", "archetype": archetype, "mesh": mesh, "labels": mesh}
    for i, folder in enumerate(config.get("image_folders") or []):
        name = Path(folder).resolve().name
        if not Path(folder).is_dir():
            raise WorkflowError(f"config key 'image_folders[{i}]': folder {folder} not found")
        if name in out or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
            raise WorkflowError(f"config key 'image_folders[{i}]': {folder} gives the dataset name {name!r}, "
                                "which is taken or not a valid name (letters, digits, _ . -); use the sample sheet to name it")
        out[name] = {"kind": "images", "images": folder}
    if config.get("samples"):
        for name, row in read_samples(config["samples"]).items():
            if name in out:
                raise WorkflowError(f"{config['samples']}: dataset name {name!r} is also a synthetic dataset of the config")
            out[name] = row
    if not out:
        raise WorkflowError("the configuration names no dataset: set synthetic.presets, buildings.archetypes, image_folders or samples")
    return out


DATASETS = configured_datasets()


def dataset(wildcards):
    try:
        return DATASETS[wildcards.dataset]
    except KeyError:
        raise WorkflowError(f"unknown dataset {wildcards.dataset!r} (configured: {', '.join(DATASETS)})") from None


def reconstructed(name):
    return DATASETS[name]["kind"] in ("synthetic", "images")


def mesh_of(wildcards):
    """The dataset's mesh: its reconstruction, or the given mesh."""
    if reconstructed(wildcards.dataset):
        return f"results/{wildcards.dataset}/reconstruct/mesh/mesh.ply"
    return dataset(wildcards)["mesh"]


def images_input(wildcards):
    """What the reconstruction reads: the rendered dataset folder or the images folder (and the rig)."""
    d = dataset(wildcards)
    out = {"images": f"resources/datasets/{wildcards.dataset}" if d["kind"] == "synthetic" else d["images"]}
    if d.get("rig"):
        out["rig"] = d["rig"]
    return out


def labels_input(wildcards):
    """Ground truth of a dataset (a synthetic reconstruction's truth comes with its report)."""
    d = dataset(wildcards)
    if d["kind"] == "synthetic":
        return {"report": f"results/{wildcards.dataset}/reconstruct/reconstruction.json"}
    return {"labels": d["labels"]}


def tile_names(wildcards):
    """The building tiles of a dataset's mesh (known once the tiles checkpoint ran)."""
    folder = checkpoints.tiles.get(dataset=wildcards.dataset).output[0]
    return [t["name"] for t in json.loads((Path(folder) / "tiles.json").read_text())["tiles"]]


def labelled():
    return [n for n, d in DATASETS.items() if d.get("labels")]


def all_outputs():
    """Per dataset its mesh (when reconstructed: a product of its own, so a deleted mesh is
    made again), roof planes and, with ground truth, evaluation; the summary."""
    out = [f"results/{n}/reconstruct/{f}" for n in DATASETS if reconstructed(n) for f in ("mesh/mesh.ply", "reconstruction.md")]
    out += expand("results/{dataset}/roofs.json", dataset=list(DATASETS))
    out += expand("results/{dataset}/evaluation.json", dataset=labelled())
    out += ["results/summary/accuracy.md", "results/summary/accuracy.html"]
    return out


def dataset_outputs(name):
    """What the summary reads of a dataset."""
    out = [f"results/{name}/roofs.json"]
    if DATASETS[name].get("labels"):
        out.append(f"results/{name}/evaluation.json")
    if reconstructed(name):
        out.append(f"results/{name}/reconstruct/reconstruction.json")
    return out


def manifest():
    """The summary's view of every dataset (see rooftops.evaluate.summary): paths of its results,
    logs and benchmark files, and where its manual / true roof-plane count comes from."""
    rows = []
    for name, d in DATASETS.items():
        counts = None
        if d["kind"] == "synthetic":
            counts = {"csv": f"resources/datasets/{name}/manual_counts.csv"}
        elif d["kind"] == "mesh" and d.get("labels") and "manual_planes" not in d:
            counts = {"labels": d["labels"], "property": config["evaluate"]["label_property"]}
        rows.append({
            "name": name, "kind": d["kind"], "archetype": d.get("archetype"),
            "results": f"results/{name}",
            "reconstruction": f"results/{name}/reconstruct" if reconstructed(name) else None,
            "manual_planes": d.get("manual_planes"), "counts_from": counts,
            "logs": [f"logs/{rule}/{name}.log" for rule in ("synth_dataset", "reconstruct", "tiles", "join", "evaluate")]
                    + [f"logs/segment/{name}"],
            "benchmarks": {rule: [f"results/benchmarks/{rule}/{name}.tsv"] for rule in ("synth_dataset", "reconstruct", "tiles", "join", "evaluate")}
                          | {"segment": [f"results/benchmarks/segment/{name}"]},
        })
    return {"datasets": rows}


def section_config_file(section):
    """One section of the configuration, written once per run for `rooftops ... --config`."""
    path = Path(f".snakemake/rooftops_{section}_config.yaml")
    path.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump({section: config.get(section, {})})
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
    return str(path)


# --- rule parameters ---------------------------------------------------------------


def synth_args(wildcards):
    """`rooftops synth` options of the synthetic section."""
    s = config["synthetic"]
    args = [f"--seed {s['seed']}"]
    for key in ("images", "size", "gsd"):
        if s.get(key) is not None:
            args.append(f"--{key} {s[key]}")
    return " ".join(args)


def reconstruct_args(wildcards, input, threads):
    """`rooftops reconstruct` arguments: the image folder, the job's threads, the rig."""
    d = dataset(wildcards)
    images = f"{input.images}/images" if d["kind"] == "synthetic" else input.images
    args = [images, f"--set features.num_threads={threads}"]
    if d.get("rig"):
        args.append(f"--rig {input.rig}")
    return " ".join(args)


def join_input(wildcards):
    """Every tile's roof planes (after the tiles checkpoint), and the reconstruction's georeference."""
    out = {
        "tiles": f"results/{wildcards.dataset}/tiles",
        "roofs": expand("results/{dataset}/buildings/{tile}/roofs.json", dataset=wildcards.dataset, tile=tile_names(wildcards)),
    }
    if reconstructed(wildcards.dataset):
        out["reconstruction"] = f"results/{wildcards.dataset}/reconstruct/reconstruction.json"
    return out


def join_args(wildcards):
    """`rooftops join` option: the reconstruction report holding the geographic origin."""
    if reconstructed(wildcards.dataset):
        return f"--reconstruction results/{wildcards.dataset}/reconstruct/reconstruction.json"
    return ""


def labels_path(wildcards, input):
    """The ground-truth labels `rooftops evaluate` reads."""
    if "report" in input.keys():
        return str(Path(input.report).parent / "truth" / "scene.ply")
    return input.labels
