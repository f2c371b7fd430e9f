# Shared definitions: the datasets of the configuration, where each one's inputs
# come from, and small helpers of the rules.  No processing happens here.
import json
import sys
from pathlib import Path

import jsonschema
import pandas as pd
import yaml
from snakemake.exceptions import WorkflowError
from snakemake.utils import validate

from rooftops.evaluate.manifest import count_images, dataset_name_problem, flight_name

# the package's command: run by the interpreter that runs this workflow (the .venv of
# `make setup`), or by the rule's own environment with --software-deployment-method conda
_CONDA = any(str(m).lower().endswith("conda") for m in workflow.deployment_settings.deployment_method)
ROOFTOPS = "python -m rooftops" if _CONDA else f"{sys.executable} -m rooftops"
SAMPLES_SCHEMA = "../schemas/samples.schema.yaml"  # relative to this file (snakemake.utils.validate)

#: the jobs of each rule, by their wildcards: one pattern of a job's log and benchmark files,
#: used by the rules' log: and benchmark: and by the summary's manifest (see manifest())
JOBS = {
    "synth_dataset": "{dataset}",
    "synth_building": "{archetype}",
    "reconstruct": "{dataset}",
    "evaluate_reconstruction": "{dataset}",
    "tiles": "{dataset}",
    "segment": "{dataset}/{tile}",
    "join": "{dataset}",
    "evaluate": "{dataset}",
}
LOG = {rule: f"logs/{rule}/{job}.log" for rule, job in JOBS.items()}
BENCHMARK = {rule: f"results/benchmarks/{rule}/{job}.tsv" for rule, job in JOBS.items()}
#: the configuration sections the rooftops commands read (`--config results/config/SECTION.yaml`)
SECTIONS = ("reconstruct", "tiles", "segment", "evaluate")


wildcard_constraints:
    dataset="[A-Za-z0-9][A-Za-z0-9_.-]*",
    tile="[A-Za-z0-9][A-Za-z0-9_.-]*",
    archetype="[a-z_]+",
    section="|".join(SECTIONS),


def _sheet_lines(sheet: Path) -> list[int]:
    """Line numbers of the sheet's data rows (what pandas reads: no blank or comment lines, no header)."""
    lines = sheet.read_text().splitlines()
    return [i for i, line in enumerate(lines, start=1) if line.strip() and not line.lstrip().startswith("#")][1:]


def read_samples(path):
    """Rows of the sample sheet, checked: {name: {images|mesh, rig, gcp, manual_planes, labels}}.

    Read as the Snakemake workflow template does (tab-separated, strings, # comments, indexed
    by name) and checked by workflow/schemas/samples.schema.yaml; messages name line and column."""
    sheet = Path(path)
    if not sheet.is_file():
        raise WorkflowError(f"config key 'samples': sample sheet {sheet} not found")
    try:
        samples = pd.read_csv(sheet, sep="\t", dtype=str, comment="#")
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise WorkflowError(f"{sheet}: not a tab-separated sample sheet ({exc})") from None
    samples.columns = [str(c).strip() for c in samples.columns]
    if "name" not in samples.columns:
        raise WorkflowError(f"{sheet}: the header row needs a 'name' column (tab-separated; has: {list(samples.columns)})")
    samples = samples.apply(lambda col: col.str.strip()).replace("", None)
    lines = _sheet_lines(sheet)
    if "manual_planes" in samples.columns:
        counts = samples["manual_planes"].astype(object)
        for i, value in enumerate(counts):
            if pd.notna(value):
                try:
                    counts.iloc[i] = int(value)
                except ValueError:
                    raise WorkflowError(f"{sheet}, line {lines[i]}, column 'manual_planes': {value!r} is not a whole number") from None
        samples["manual_planes"] = counts
    samples = samples.set_index("name", drop=False)
    try:
        validate(samples, SAMPLES_SCHEMA)
    except WorkflowError:
        # the first row the schema refuses, in words: line, column, what is wrong
        schema = yaml.safe_load((Path(workflow.basedir) / "workflow" / "schemas" / "samples.schema.yaml").read_text())
        for i, record in enumerate(samples.to_dict("records")):
            row = {k: v for k, v in record.items() if pd.notna(v)}
            error = jsonschema.exceptions.best_match(jsonschema.Draft202012Validator(schema).iter_errors(row))
            if error is not None:
                column = f", column '{error.path[0]}'" if error.path else ""
                hint = " (give exactly one of the columns images and mesh)" if error.validator == "oneOf" else ""
                raise WorkflowError(f"{sheet}, line {lines[i]}{column}: {error.message}{hint}") from None
        raise
    rows = {}
    for i, (name, record) in enumerate(zip(samples.index, samples.to_dict("records"))):
        where = f"{sheet}, line {lines[i]}"
        row = {k: v for k, v in record.items() if pd.notna(v) and k != "name"}
        if name in rows:
            raise WorkflowError(f"{where}: dataset name {name!r} is used twice")
        problem = dataset_name_problem(name)
        if problem:
            raise WorkflowError(f"{where}, column 'name': {problem}")
        for column, want_dir in (("images", True), ("mesh", False), ("rig", False), ("gcp", False), ("labels", False)):
            if column in row and not (Path(row[column]).is_dir() if want_dir else Path(row[column]).is_file()):
                kind = "folder" if want_dir else "file"
                raise WorkflowError(f"{where} (dataset {name!r}), column '{column}': {kind} {row[column]} not found")
        if "images" in row and not count_images(row["images"], _extensions(), stop=1):
            raise WorkflowError(f"{where} (dataset {name!r}), column 'images': folder {row['images']} holds no images "
                                f"(extensions read: {_extensions()}; reconstruct.images.extensions)")
        if "gcp" in row and "images" not in row:
            raise WorkflowError(f"{where} (dataset {name!r}), column 'gcp': ground control points need a dataset "
                                "with images (column images), not a ready mesh")
        row["kind"] = "images" if "images" in row else "mesh"
        rows[name] = row
    return rows


def _extensions():
    """The image extensions `rooftops reconstruct` reads (reconstruct.images.extensions)."""
    return ((config.get("reconstruct") or {}).get("images") or {}).get("extensions") or ".jpg,.jpeg,.png,.tif,.tiff"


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
        key = f"config key 'image_folders[{i}]'"
        if not Path(folder).is_dir():
            raise WorkflowError(f"{key}: folder {folder} not found")
        name = flight_name(folder)  # flight/images -> flight, as OpenDroneMap names a project
        problem = "it is taken by another dataset" if name in out else dataset_name_problem(name)
        if problem:
            raise WorkflowError(f"{key}: {folder} gives the dataset name {name!r}: {problem}; use the sample sheet "
                                "(config key samples) to name it")
        if not count_images(folder, _extensions(), stop=1):
            raise WorkflowError(f"{key}: folder {folder} holds no images (extensions read: {_extensions()}; "
                                "reconstruct.images.extensions)")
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


def tiles_input(wildcards):
    """What the tiles read: the mesh and, of a reconstruction, its dense points (each tile is meshed again from them)."""
    out = {"mesh": mesh_of(wildcards)}
    if reconstructed(wildcards.dataset):
        out["points"] = f"results/{wildcards.dataset}/reconstruct/mesh/fused.ply"
    return out


def images_input(wildcards):
    """What the reconstruction reads: the rendered dataset folder or the images folder (and the rig,
    the ground control points of the sheet's gcp column; without it `rooftops reconstruct` uses a
    gcp_list.txt beside the images by itself)."""
    d = dataset(wildcards)
    out = {"images": f"resources/datasets/{wildcards.dataset}" if d["kind"] == "synthetic" else d["images"]}
    if d.get("rig"):
        out["rig"] = d["rig"]
    if d.get("gcp"):
        out["gcp"] = d["gcp"]
    return out


def labels_input(wildcards):
    """Ground truth of a dataset (a synthetic one's: truth/scene.ply of rule evaluate_reconstruction)."""
    return {"labels": dataset(wildcards)["labels"]}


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
    if DATASETS[name]["kind"] == "synthetic":
        out.append(f"results/{name}/reconstruct/truth/truth.json")
    return out


#: the timed stages of a dataset in pipeline order, as the summary names them: (stage, rule)
STAGES = (
    ("synth", "synth_dataset"),
    ("synth", "synth_building"),
    ("reconstruct", "reconstruct"),
    ("truth", "evaluate_reconstruction"),
    ("tiles", "tiles"),
    ("segment", "segment"),
    ("join", "join"),
    ("evaluate", "evaluate"),
)
#: the format of the summary's manifest (rooftops.evaluate.manifest)
MANIFEST_FORMAT, MANIFEST_VERSION = "rooftops.summary_manifest", 1


def stage_rules(name):
    """The rules that run for dataset ``name``."""
    d = DATASETS[name]
    return {
        "synth_dataset": d["kind"] == "synthetic",
        "synth_building": d["kind"] == "mesh" and bool(d.get("archetype")),
        "reconstruct": reconstructed(name),
        "evaluate_reconstruction": d["kind"] == "synthetic",
        "tiles": True, "segment": True, "join": True,
        "evaluate": bool(d.get("labels")),
    }


def manifest():
    """The summary's dataset list before the run's files are known (rooftops.evaluate.manifest's format,
    resolved by workflow/scripts/summary.py): per dataset its results, and per stage the log and benchmark
    file of its rule's job (LOG, BENCHMARK); the segment jobs' files have a {tile} left, with the tiles
    folder that names them, and where the manual / true roof-plane count comes from is in counts_from."""
    rows = []
    for name, d in DATASETS.items():
        counts = None
        if d["kind"] == "synthetic":
            counts = {"csv": f"resources/datasets/{name}/manual_counts.csv"}
        elif d["kind"] == "mesh" and d.get("labels") and "manual_planes" not in d:
            counts = {"labels": d["labels"], "property": config["evaluate"]["label_property"]}
        job = {"dataset": name, "archetype": d.get("archetype") or "", "tile": "{tile}"}
        runs = stage_rules(name)
        stages = []
        for stage, maker in STAGES:
            if not runs[maker]:
                continue
            entry = {"stage": stage, "benchmark": BENCHMARK[maker].format(**job), "log": LOG[maker].format(**job)}
            if maker == "reconstruct":  # its report breaks it down (sparse, dense, mesh)
                entry["parts"] = f"results/{name}/reconstruct/reconstruction.json"
            if "{tile}" in JOBS[maker]:
                entry["tiles"] = f"results/{name}/tiles"
            stages.append(entry)
        rows.append({
            "name": name, "kind": d["kind"], "status": None, "archetype": d.get("archetype"),
            "results": f"results/{name}",
            "reconstruction": f"results/{name}/reconstruct" if reconstructed(name) else None,
            "manual_planes": d.get("manual_planes"), "counts_from": counts,
            "stages": stages,
        })
    return {"format": MANIFEST_FORMAT, "format_version": MANIFEST_VERSION, "datasets": rows}


def section_config(section):
    """The file of one section of the configuration for `rooftops ... --config` (rule section_config)."""
    return f"results/config/{section}.yaml"


def section_text(wildcards):
    return yaml.safe_dump({wildcards.section: config.get(wildcards.section, {})})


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
    """`rooftops reconstruct` arguments: the image folder, the job's threads, the rig, the GCPs."""
    d = dataset(wildcards)
    images = f"{input.images}/images" if d["kind"] == "synthetic" else input.images
    args = [images, f"--set features.num_threads={threads}"]
    if d.get("rig"):
        args.append(f"--rig {input.rig}")
    if d.get("gcp"):
        args.append(f"--gcp {input.gcp}")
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
    return input.labels
