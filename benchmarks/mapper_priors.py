"""Do COLMAP's GPS pose priors stop a wrong glue?  (issue 12)

Maps the database of a finished run again, with
``IncrementalPipelineOptions.use_prior_position`` false and true, fits each
model to the GPS (:func:`rooftops.recon.georeference.align_reconstruction`)
and prints the registered images, the GPS inliers, the images that disagree
with their GPS and the time.  Use the ``run_old`` folder of
``benchmarks/repeated_texture.py --old --keep DIR`` (its model is the glued one)::

    .venv/bin/python benchmarks/mapper_priors.py DIR/run_old/sparse/database.db DIR/data/images
"""

from __future__ import annotations

import cv2  # noqa: F401  # isort: skip  (before pycolmap)
import argparse
import shutil
import tempfile
import time
from pathlib import Path

import pycolmap

from rooftops.config import GeoreferenceConfig, ImagesConfig
from rooftops.recon.georeference import align_reconstruction
from rooftops.recon.images import scan_images


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("database", type=Path, help="database.db of a run's sparse stage")
    ap.add_argument("images", type=Path, help="the run's image folder")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    images = scan_images(args.images, ImagesConfig())
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        db = work / "database.db"
        shutil.copy(args.database, db)  # the mapper does not change it; a copy keeps the run intact
        for use in (False, True):
            options = pycolmap.IncrementalPipelineOptions()
            options.num_threads = args.threads
            options.random_seed = 0
            options.ba_use_gpu = False
            options.image_names = images.names
            options.use_prior_position = use
            pycolmap.set_random_seed(0)
            out = work / f"model_{int(use)}"
            out.mkdir()
            t0 = time.perf_counter()
            models = pycolmap.incremental_mapping(db, args.images, out, options=options)
            seconds = time.perf_counter() - t0
            rec = max(models.values(), key=lambda r: r.num_reg_images())
            _, st = align_reconstruction(rec, images, GeoreferenceConfig(), seed=0)
            print(f"use_prior_position={use}: mapping {seconds:.0f} s, {rec.num_reg_images()} registered, GPS inliers "
                  f"{st.get('gps_inliers')}, {len(st.get('disagreeing', []))} disagreeing, GPS residual median "
                  f"{st.get('gps_residual_median_m', float('nan')):.3f} m max {st.get('gps_residual_max_m', float('nan')):.1f} m",
                  flush=True)


if __name__ == "__main__":
    main()
