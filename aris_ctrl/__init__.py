"""aris-ctrl: Kane's-method models and controller design for the Active Rack Isolation System.

The pipeline, stage by stage (each module imports only from those above it):

``params``      model files → validated physical data in ft, slug, lbf, s, rad
``kane``        a generic Kane's-method engine on CasADi symbolics
``plant``       the ARIS truth model and nonlinear model built with ``kane``
``simulate``    CasADi integrators with linkage-closure and full-extension monitoring
"""

import os
from importlib.metadata import PackageNotFoundError, version

STAGES = ("errors", "conventions", "files", "numerics", "model", "mechanics", "analysis",
          "io", "design", "report", "paper", "cli")

# The toolbox's matrices are small (at most ~100 × 100): BLAS threads only cost.  With
# OpenBLAS's default threading an H∞ synthesis on the design plant takes 20–70 s when the
# machine is busy, 1.7 s single-threaded.  Effective only when aris_ctrl is imported before
# numpy; set OPENBLAS_NUM_THREADS yourself to choose otherwise.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

try:
    __version__ = version("aris-ctrl")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"
