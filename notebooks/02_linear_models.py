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
# # Linear models of ARIS
#
# The nonlinear model is linearized exactly (automatic differentiation, the reference's
# AUTOTAYLOR) about home.  The result is a `control.StateSpace` with named signals; the
# reduced-mass model (arm and pushrod masses zero, reference §8) differs little.

# %%
import warnings

import control as ct
import numpy as np

from aris_ctrl.analysis.linearize import linearize
from aris_ctrl.model.reader import load_model
from aris_ctrl.mechanics.plant import build_plant

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    model = load_model().without_umbilicals()  # moderate stiffness, 1 lbf·ft/rad
full = linearize(build_plant(model))
reduced = linearize(build_plant(model.reduced_mass()))
print(full)

# %%
f_full = np.sort(np.abs(np.linalg.eigvals(full.A).imag))[::2] / (2 * np.pi)
f_red = np.sort(np.abs(np.linalg.eigvals(reduced.A).imag))[::2] / (2 * np.pi)
for a, b in zip(f_full, f_red, strict=True):
    print(f"{a:8.4f} Hz  {b:8.4f} Hz   ({100 * (b / a - 1):+.2f} %)")

# %% [markdown]
# ## Response to the reference's constant test input (figure 8)

# %%
t = np.linspace(0, 10, 501)
u = np.zeros((full.ninputs, len(t)))
u[full.input_labels.index("fd_x")] = 1.0
resp = ct.forced_response(full, t, u)
x_out = resp.outputs[full.output_labels.index("x")]
print(f"peak CoM displacement along x: {np.abs(x_out).max():.4f} ft")
