"""aris-ctrl: Kane's-method models and controller design for the Active Rack Isolation System.

The pipeline, stage by stage.  A module imports only from its own stage and the stages
above it (:data:`STAGES`, in this order; ``tests/test_architecture.py`` checks it, finds
no import cycle, and no private ``_name`` used outside its module):

``errors``        the toolbox's exception and warning types
``conventions``   axis, state and input names, the transmission limit, units, constants
``files``         writing files whole, JSON-ready values, the TOML reader base
``numerics/``     ``codegen`` (compile any CasADi Function to C), ``cache`` (the cache
                  folder, entries of serialized Functions), ``chunked`` and ``stepper``
                  (a step function over many samples: chunks of one ``mapaccum``, or the
                  step and its loop compiled) — nothing ARIS-specific
``model/``        ``data`` (the validated physical data classes), ``reader`` (model files)
``mechanics/``    ``kane`` (a generic Kane's-method engine on CasADi), ``linkage`` (one
                  linkage's kinematics), ``plant`` (the truth and nonlinear models),
                  ``plant_cache`` (built plants on disk), ``kinematics`` (poses, rattle space)
``analysis/``     ``simulate``, ``compiled`` (the plant's Functions in C), ``linearize``
                  (exact linearization), ``modes`` (modal analysis)
``io/``           ``export`` (linear models to .mat/.npz), ``gains`` (gain files),
                  ``controller_c`` (a discrete controller as standalone C)
``design/``       ``spec`` (design files), ``methods`` (the synthesis-method registry),
                  ``plant`` (the generalized plant), ``synthesis`` (LQR, LQG, H2, H∞ Riccati
                  and LMI), ``loop`` (norms, discretization, margins, the closed loop),
                  ``validate`` (the nonlinear closed loop), ``requirements`` (the ISS
                  requirement), ``job`` (:func:`~aris_ctrl.design.job.run_design`)
``report/``       ``report`` (the design report folder), ``views`` (matplotlib views)
``paper/``        the reference's figures (NASA/TM-2004-213552)
``cli/``          the ``aris-design`` command line

Units inside are ft, slug, lbf, s, rad (:data:`aris_ctrl.conventions.INTERNAL_UNITS`).
"""

import os
from importlib.metadata import PackageNotFoundError, version

#: The stages of the pipeline, top (imported by everything) to bottom (imports from all).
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
