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
import dataclasses
import tempfile
from pathlib import Path

from aris_ctrl.design.spec import RobustnessSpec, designs_dir, load_design
from aris_ctrl.design.job import run_design
from aris_ctrl.report.report import design_figures, failed_checks

# the job's robust step, cheap here: the nominal margins only (the design file's default
# adds the 16 vertices of the uncertainty box and μ; notebook 06 and `aris-design
# robustness` go further)
spec = dataclasses.replace(load_design(designs_dir() / "hinf_default.toml"),
                           robustness=RobustnessSpec(vertices=False, mu=False,
                                                     margin_points=40))
out = Path(tempfile.mkdtemp())
rep = run_design(spec, out, validate=False)
m = rep.figures_of_merit()
print(m["method"], "cost/norm achieved:", m["norm"], m["norm_type"])
print("files:", [Path(f).name for f in rep.files])
for line in failed_checks(m):  # what `aris-design design` prints as FAILED (exit 1)
    print("FAILED:", line)

# %% [markdown]
# The report's pictures (`aris_ctrl.report.report.design_figures`): the transmissibility as
# the sampled loop's curve on a dense grid (1e-3 to 500 Hz) with the passive plant behind it
# and the values at the dwell frequencies; the loop-shaping picture in design coordinates
# (where the weights apply); the multiloop disk margin versus frequency.

# %%
figs = design_figures(rep, m)
figs["transmissibility.png"]

# %%
figs["loop_shapes.png"]

# %%
figs["disk_margin.png"]

# %% [markdown]
# The solver's claim is never trusted: the toolbox recomputes it from the closed loop.  The
# shipped design is H∞ loop shaping (McFarlane–Glover), whose claim is on the shaped loop's
# normalised-coprime-factor norm: γ claimed against 1/b achieved, b the stability margin
# recomputed from the loop.  The weighted design plant's norm is printed too, but this design
# does not minimise it, so no γ is claimed for it.

# %%
sol = m["solver"]
if sol.get("ncf_margin") is not None:
    print(f"NCF γ claimed {sol['ncf_gamma']:.4f} (γ_min {sol['gamma_min']:.4f}), achieved "
          f"1/b {1 / sol['ncf_margin']:.4f}; weighted plant's norm {m['norm']:.4g}")
    assert 1 / sol["ncf_margin"] <= sol["ncf_gamma"] * (1 + 1e-6)
else:
    print(f"γ claimed {m['gamma_claimed']:.4f}, achieved {m['norm']:.4f} "
          f"({100 * (m['norm'] / m['gamma_claimed'] - 1):+.2f} %)")
assert m["norm"] < float("inf")  # finite: the closed loop is stable
