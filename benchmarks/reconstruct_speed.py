"""Time and peak memory per stage of `rooftops reconstruct` on a synthetic dataset.

Renders the gable preset with --images N [N ...] at --size (default 30 and 60 at 1600x1200), reconstructs
it with the default configuration, prints each stage's seconds and peak memory and the
ground-truth scores of ``rooftops evaluate-reconstruction``.  Target: 60 images to a mesh in <= 15 min, <= 8 GiB.

    .venv/bin/python benchmarks/reconstruct_speed.py [--images 30 60] [--size 1600x1200] [--keep DIR]
"""

import argparse
import json
import tempfile
import time
from pathlib import Path

from rooftops.cli import main


def bench(scene: str, images: int, size: str, work: Path) -> None:
    data, run = work / "data", work / "run"
    assert main(["synth", scene, "-o", str(data), "--images", str(images), "--size", size, "--quiet"]) == 0
    t = time.perf_counter()
    assert main(["reconstruct", str(data / "images"), "-o", str(run), "--quiet"]) == 0
    total = time.perf_counter() - t
    r = json.loads((run / "reconstruction.json").read_text())
    s = r["sparse"]
    print(f"{scene}: {s['images_given']} images {size}; registered {s['registered']} "
          f"({100 * s['registered_fraction']:.0f} %), reprojection {s['mean_reprojection_error_px']:.3f} px")
    for name, st in r["stages"].items():
        print(f"  {name:7s} {st['seconds']:7.1f} s  peak {st['peak_rss_gib']:.2f} GiB")
    print(f"  total   {total:7.1f} s  (target for 60 images: <= 900 s, <= 8 GiB)")
    sfm = s.get("seconds", {})
    print("  sparse steps: " + ", ".join(f"{k} {v:.0f} s" for k, v in sfm.items()))
    # the truth comparison is an evaluation step of its own (RUN/truth/truth.json)
    assert main(["evaluate-reconstruction", str(run), str(data), "--quiet"]) == 0
    t = json.loads((run / "truth" / "truth.json").read_text())
    if "cameras" in t:
        c = t["cameras"]
        print(f"  cameras: max position error {c['position_error_m']['max']:.3f} m "
              f"({100 * c['position_error_of_altitude']['max']:.2f} % of altitude), max rotation {c['rotation_error_deg']['max']:.3f} deg")
    for part, sc in t.get("surface", {}).items():
        print(f"  {part}: accuracy / completeness at 10 cm {100 * sc['accuracy']['0.1']:.1f} / {100 * sc['completeness']['0.1']:.1f} %")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scene", default="gable")
    parser.add_argument("--images", type=int, nargs="+", default=[30, 60])
    parser.add_argument("--size", default="1600x1200")
    parser.add_argument("--keep", type=Path, help="work here instead of a temporary folder")
    args = parser.parse_args()
    for n in args.images:
        with tempfile.TemporaryDirectory() as tmp:
            work = (args.keep / str(n)) if args.keep else Path(tmp)
            bench(args.scene, n, args.size, work)
