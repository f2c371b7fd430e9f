"""rooftops: UAV oblique images to building meshes and their roof planes."""

import os as _os
import sys as _sys

__version__ = "0.1.0"

# numba's parallel kernels run on OpenMP, else on numba's own work queue, TBB last: the
# libtbb that Open3D and pymeshlab load is older than numba accepts, and numba says so
# on stderr at the first parallel kernel after one of them was imported
_os.environ.setdefault("NUMBA_THREADING_LAYER_PRIORITY", "omp workqueue tbb")
if "numba" in _sys.modules:
    _sys.modules["numba"].config.THREADING_LAYER_PRIORITY = _os.environ["NUMBA_THREADING_LAYER_PRIORITY"].split()
