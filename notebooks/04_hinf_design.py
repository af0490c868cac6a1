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
from aris_ctrl.report import robustness as RB
from aris_ctrl.report.report import failed_checks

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
# The transmissibility as the report draws it: the sampled loop's curve on a dense grid
# (1e-3 to 500 Hz), the passive plant behind it, the values at the dwell frequencies.

# %%
curves = RB.dense_transmissibility(rep.design_plant, rep.controller_d,
                                   extra_hz=m["transmissibility_linear_db"]["freqs_hz"])
RB.plot_transmissibility_dense(curves, spec.name, linear_db=m["transmissibility_linear_db"])

# %% [markdown]
# The loop-shaping picture (design coordinates, where the weights apply) and the
# multiloop disk margin versus frequency (`control.disk_margins`).

# %%
RB.plot_loop_shapes(RB.loop_shapes(rep.design_plant, rep.result.controller,
                                   gamma=rep.result.hinf), spec.name)

# %%
RB.plot_disk_margins(rep.robustness["margins"], spec.name)

# %% [markdown]
# The solver's claimed γ is never trusted: the toolbox reports the norm achieved by the
# closed loop itself (sb10ad's central controller can miss its claim by a fraction of a per
# cent on this 54-state plant).

# %%
print(f"γ claimed {m['gamma_claimed']:.4f}, achieved {m['norm']:.4f} "
      f"({100 * (m['norm'] / m['gamma_claimed'] - 1):+.2f} %)")
assert m["norm"] < float("inf")  # finite: the closed loop is stable
