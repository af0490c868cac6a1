"""Session-wide fixtures: the 48-coordinate model is built once per test run."""

from __future__ import annotations

import os
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: see aris_ctrl/__init__.py

import matplotlib  # noqa: E402
import pytest  # noqa: E402

matplotlib.use("Agg")
# The suite runs the interpreted Functions: compiling each plant variant's C takes ~50 s on
# a cold cache. tests/test_codegen.py switches compiled code on for itself and checks that
# compiled and interpreted results agree to 1e-12.
os.environ.setdefault("ARIS_CTRL_COMPILE", "0")


def _quiet_load(*args, **kwargs):
    from aris_ctrl.model.reader import load_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the reference's DCM repairs are tested elsewhere
        return load_model(*args, **kwargs)


@pytest.fixture(scope="session")
def nominal_model():
    """The nominal model file (moderate stiffness, 1 lbf·ft/rad)."""
    return _quiet_load()


@pytest.fixture(scope="session")
def low_model():
    """The nominal model at negligible stiffness (0.001 lbf·ft/rad)."""
    return _quiet_load(variant="low")


@pytest.fixture(scope="session")
def single_model():
    """One linkage: an unconstrained 6-DOF chain."""
    from pathlib import Path

    return _quiet_load(Path(__file__).resolve().parents[1] / "models" / "aris_single.toml")


@pytest.fixture(scope="session")
def nominal_plant(nominal_model):
    """The 48-coordinate nonlinear model (stiffness is a run-time parameter)."""
    from aris_ctrl.mechanics.plant import build_plant

    return build_plant(nominal_model)


@pytest.fixture(scope="session")
def reduced_plant(nominal_model):
    """The reduced-mass variant (arm and pushrod mass properties zero)."""
    from aris_ctrl.mechanics.plant import build_plant

    return build_plant(nominal_model.reduced_mass())


@pytest.fixture(scope="session")
def single_plant(single_model):
    from aris_ctrl.mechanics.plant import build_plant

    return build_plant(single_model)


@pytest.fixture(scope="session")
def truth(nominal_model):
    from aris_ctrl.mechanics.plant import build_truth

    return build_truth(nominal_model)


@pytest.fixture(scope="session")
def k_low(low_model):
    import numpy as np

    return np.concatenate([lk.stiffness for lk in low_model.linkages])


@pytest.fixture(scope="session")
def paper_ctx():
    """The figures' context: plants built once, simulation runs shared between figures."""
    from aris_ctrl.paper import PaperContext

    return PaperContext()


@pytest.fixture(scope="session")
def figure2_run(paper_ctx):
    """The run of figures 2 and 3, exactly as the paper figures make it."""
    from aris_ctrl.paper.configuration import figure2_run

    return figure2_run(paper_ctx)
