"""Speed of `rooftops synth`: a whole dataset (render, JPEG + EXIF, ground truth), images per second.

The issue's target: a 60-image 1600x1200 dataset in at most 2 minutes on 2 cores.

    .venv/bin/python benchmarks/synth_speed.py [--scene gable] [--images 60] [--size 1600x1200]
"""

import argparse
import tempfile
import time
from pathlib import Path

from rooftops.synth.dataset import generate
from rooftops.synth.presets import resolve

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scene", default="gable")
    parser.add_argument("--images", type=int, default=60)
    parser.add_argument("--size", default="1600x1200")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    name, spec, config = resolve(args.scene, seed=args.seed, images=args.images, size=args.size)
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        record = generate(Path(tmp) / name, spec, config, name=name, progress=False)
        dt = time.perf_counter() - t
    n = len(record["images"])
    w, h = config.rig.width, config.rig.height
    print(f"{name}: {n} images of {w}x{h} in {dt:.1f} s = {n / dt:.2f} images/s ({dt / n:.2f} s per image, "
          f"{n * w * h / dt / 1e6:.1f} Mpx/s); target for 60 at 1600x1200: <= 120 s")
