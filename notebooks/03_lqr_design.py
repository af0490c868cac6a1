# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # An LQG isolation design
#
# `designs/lqr_default.toml` asks for an LQR state feedback with a Kalman filter (LQG) on
# the design plant: the linear model with its coil lags, accelerometer heads and gap sensors,
# weighted for isolation (flotor acceleration) and rattle space (relative position).  The
# whole job is one call; here without the long nonlinear validation.

# %%
import tempfile
from pathlib import Path

from aris_ctrl.design.spec import designs_dir
from aris_ctrl.design.job import run_design
from aris_ctrl.report.report import plot_transmissibility

out = Path(tempfile.mkdtemp())
rep = run_design(designs_dir() / "lqr_default.toml", out, validate=False)
m = rep.figures_of_merit()
print(m["method"], "cost/norm achieved:", m["norm"], m["norm_type"])
print("files:", [Path(f).name for f in rep.files])

# %%
fig = plot_transmissibility(m)
