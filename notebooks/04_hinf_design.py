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
# # An H∞ isolation design
#
# `designs/hinf_default.toml` asks for an H∞ output-feedback controller (Riccati, slycot) on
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
rep = run_design(designs_dir() / "hinf_default.toml", out, validate=False)
m = rep.figures_of_merit()
print(m["method"], "cost/norm achieved:", m["norm"], m["norm_type"])
print("files:", [Path(f).name for f in rep.files])

# %%
fig = plot_transmissibility(m)

# %% [markdown]
# The solver's claimed γ is never trusted: the toolbox reports the norm achieved by the
# closed loop itself (sb10ad's central controller can miss its claim by a fraction of a per
# cent on this 54-state plant).

# %%
print(f"γ claimed {m['gamma_claimed']:.4f}, achieved {m['norm']:.4f} "
      f"({100 * (m['norm'] / m['gamma_claimed'] - 1):+.2f} %)")
assert m["norm"] < float("inf")  # finite: the closed loop is stable
