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

import matplotlib.pyplot as plt
import numpy as np

from aris_ctrl.designfile import designs_dir
from aris_ctrl.gains import run_design

out = Path(tempfile.mkdtemp())
rep = run_design(designs_dir() / "lqr_default.toml", out, validate=False)
m = rep.figures_of_merit()
print(m["method"], "cost/norm achieved:", m["norm"], m["norm_type"])
print("files:", [Path(f).name for f in rep.files])

# %%
lin = m["transmissibility_linear_db"]
f = np.asarray(lin["freqs_hz"])
T = np.asarray(lin["discrete"])
fig, ax = plt.subplots(figsize=(7, 4))
for j, name in enumerate(lin["axes"]):
    ax.semilogx(f, T[:, j], "o-", label=name)
ax.axhline(-20, ls=":", color="k")
ax.set(xlabel="frequency (Hz)", ylabel="transmissibility (dB)", title="LQG, linear loop")
ax.legend(ncol=3)
