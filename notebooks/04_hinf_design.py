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

# %% [markdown]
# ## What the robustification does to the shaping
#
# The shaping `G_s = W2 G` (here the classical isolation loop with robust_default's filter)
# sets the loop where it is high; the NCF step keeps it only up to a factor: wherever
# `σ(G_s) > √(γ² − 1)`, every controller with margin `1/γ` has
# `σ(K∞) ≥ (σ(G_s) − √(γ² − 1)) / (√(γ² − 1) σ(G_s) + 1)` (McFarlane–Glover;
# `aris_ctrl.design.loopshaping.controller_gain_bound`), which tends to `1/√(γ² − 1)` —
# 0.67 at this file's γ.  On ARIS `γ_min` ≈ 1.77 is set by the 30–60 Hz crossover (the
# coils' lag and the delay), so the isolation band loses 4–6 dB of loop gain to the step.
# That is why the file's gains are raised above `robust_default`'s and its γ is 1.02 γ_min
# rather than the usual 1.1.

# %%
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from aris_ctrl.design import synthesis as syn  # noqa: E402
from aris_ctrl.design.loopshaping import (  # noqa: E402
    controller_gain_bound, ncf_controller, shaped_plant)
from aris_ctrl.design.methods import method_options, shaping_options  # noqa: E402

opts = method_options("hinf", spec.synthesis)
dp = rep.design_plant
Gs = shaped_plant(dp, -syn.classical(dp, **shaping_options(opts)).controller)
Kinf, gmin, gam = ncf_controller(Gs, opts["suboptimality"])
f = np.logspace(-3, np.log10(500), 300)


def singular_values(H):
    """σ(H(j2πf)) on the grid f, largest first."""
    return np.array([np.linalg.svd(H(2j * np.pi * x), compute_uv=False) for x in f])


sg, sk = singular_values(Gs), singular_values(Kinf)
bound = controller_gain_bound(sg[:, -1], gam)
plt.loglog(f, sg[:, -1], label="σ_min(G_s), the shaping")
plt.loglog(f, sk[:, -1], label="σ_min(K∞)")
plt.loglog(f, bound, "--", label="McFarlane–Glover bound on σ_min(K∞)")
plt.axhline(1 / np.sqrt(gam ** 2 - 1), color="0.6", lw=0.8)
plt.xlabel("Hz"), plt.legend(), plt.grid(True, which="both", alpha=0.3)
plt.show()
band = (f >= 0.1) & (f <= 10)
print(f"γ_min {gmin:.3f}, γ {gam:.3f}; σ_min(K∞) over 0.1–10 Hz: {sk[band, -1].min():.2f}–"
      f"{sk[band, -1].max():.2f} (bound's limit 1/√(γ²−1) = {1 / np.sqrt(gam ** 2 - 1):.2f})")
has = np.isfinite(bound)
assert np.all(sk[has, -1] >= bound[has] * (1 - 1e-6)) and sk[band, -1].max() < 1
