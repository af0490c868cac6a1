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
# # Closed-loop validation on the nonlinear plant
#
# The LQG design of `designs/lqr_default.toml` is checked where it has to work: on the
# nonlinear 48-coordinate plant (CasADi), with the coil lags, the umbilicals and — for the
# sampled controller — a zero-order hold at 1 kHz.  Three questions:
#
# 1. Is the loop stable away from home, where the linkages' geometry differs from the design
#    model?
# 2. Does the nonlinear loop isolate as the linear prediction says (sine dwells)?
# 3. With an ISS-like stator environment and the sensors' noise, does the rack meet the ISS
#    vibratory requirement, inside its rattle space and the coils' force limit?
#
# `aris-design design designs/lqr_default.toml` does all of this (five frequencies, six
# axes, 60 s of broadband); here a shorter version, step by step.  (This notebook used the
# H∞ design until it became a loop-shaping design with wide margins over the uncertainty box,
# which gives up the 10-Hz roll target — −53 dB, see the design file; the retuned LQG design
# gives it up too, −49 dB: its crossover sits near 20 Hz so that two extra samples of delay
# cost little, and a loop rolled off that early cannot also reach −60 dB at 10 Hz —
# benchmarks/roll_10hz_bound.py finds that a second-order roll-off with lead would.)

# %%
import tempfile
import warnings

import matplotlib.pyplot as plt
import numpy as np

from aris_ctrl.mechanics.plant_cache import load_or_build
from aris_ctrl.design.spec import design_model, designs_dir, load_design
from aris_ctrl.design.job import run_design
from aris_ctrl.design.requirements import check_requirement, iss_like_stator_acceleration, plot_requirement
from aris_ctrl.conventions import AXES
from aris_ctrl.design.validate import (
    DwellRunner,
    dwell_amplitude,
    inertial_start,
    measurement_noise,
    pose_robustness,
    simulate_closed_loop,
)

warnings.simplefilter("ignore")
spec = load_design(designs_dir() / "lqr_default.toml")
model = design_model(spec)
plant = load_or_build(model)  # the nonlinear plant (cached on disk after the first build)
k = np.concatenate([lk.stiffness for lk in model.linkages])
c = np.concatenate([lk.damping for lk in model.linkages])
rep = run_design(spec.path, tempfile.mkdtemp(), validate=False, plant=plant, robustness=False)
dp, Kc, Kd = rep.design_plant, rep.controller, rep.controller_d
print(f"controller: {Kc.nstates} states, sampled at {1 / Kd.dt:g} Hz")

# %% [markdown]
# ## 1. Stability across the rattle space
#
# The continuous loop's Jacobian (exact AD of the nonlinear plant) at rest at ±0.02 ft and
# ±0.01 rad on each axis.  (Without the design plant's input-uncertainty channel the weighted
# H∞ optimum cancels the umbilicals' stiffness and this check fails; see
# `tests/test_validate.py`.)

# %%
rob = pose_robustness(plant, dp, Kc, stiffness=k, damping=c, translation=0.02, rotation=0.01)
for axis, offset, re in rob["per_pose"]:
    print(f"{axis:>5} {offset:+.3f}: max Re λ = {re:+.4f} 1/s")
assert rob["max_real_part"] < 0

# %% [markdown]
# ## 2. Sine dwells: nonlinear vs linear
#
# One `DwellRunner` builds the loop once (frequency and amplitude are parameters); each dwell
# starts in the linear loop's periodic steady state and is measured over its last period.

# %%
runner = DwellRunner(plant, dp, Kc, stiffness=k, damping=c)
freqs = [0.01, 0.1, 1.0, 10.0]
meas = np.zeros((len(freqs), 6))
for i, f in enumerate(freqs):
    for a in range(6):
        T, _ = runner(f, a, dwell_amplitude(f, a, spec.validation.amplitude_ft))
        meas[i, a] = 20 * np.log10(abs(T))
fgrid = np.logspace(-3, 2, 200)
lin = 20 * np.log10(dp.transmissibility(Kc, fgrid))
fig, axs = plt.subplots(2, 3, figsize=(11, 6), sharex=True, sharey=True)
for a, ax in enumerate(axs.ravel()):
    ax.semilogx(fgrid, lin[:, a], label="linear")
    ax.semilogx(freqs, meas[:, a], "s", mfc="none", label="nonlinear dwell")
    ax.axhline(-20, ls=":", color="C3")
    ax.axhline(-60, ls=":", color="C3")
    ax.set_title(AXES[a])
    ax.grid(True, which="both", alpha=0.3)
axs[0, 0].legend()
fig.suptitle("stator → flotor acceleration (dB)")
lin_at = 20 * np.log10(dp.transmissibility(Kc, freqs))
print("nonlinear − linear (dB):\n", np.round(meas - lin_at, 2))
# (10 Hz: the retuned LQG keeps its crossover near 20 Hz to survive two extra samples of
# delay over the uncertainty box, so roll is about −49 dB there, not −60: see the design file.)
assert np.all(meas[1] < -20) and np.all(meas[3] < -45)

# %% [markdown]
# ## 3. Broadband: ISS-like stator, sensor noise, sampled controller
#
# The rack starts at rest in inertial space (minus the stator's own motion), the controller
# runs at 1 kHz behind a zero-order hold, and white noise at the design's densities is added
# to every accelerometer axis and gap.

# %%
h = float(Kd.dt)
t = np.arange(int(8.0 / h) + 1) * h  # 8 s here; the main job runs 60 s
S = iss_like_stator_acceleration(t, factor=spec.validation.spectrum_factor, seed=1)
z0 = np.zeros(12 + Kd.nstates + dp.n_act)
z0[:12] = inertial_start(t, S)
run = simulate_closed_loop(plant, dp, Kd, t, S, z0, stiffness=k, damping=c,
                           noise=measurement_noise(dp, len(t) - 1, h))
m = run.margins(spec.rattle_space, spec.force_limit)
print(f"largest gap {m['max_gap_ft']:.4f} ft of {spec.rattle_space} ft; largest coil force "
      f"{m['max_force_lbf']:.3f} lbf of {spec.force_limit} lbf; smallest transmission "
      f"{m['min_transmission']:.3f}")
assert m["rattle_margin"] > 0 and m["force_margin"] > 0 and not m["full_extension"]

# %%
req = check_requirement(run.t, run.flotor_acc)
stator = check_requirement(run.t, run.stator)
fig = plot_requirement(req, stator=stator)
print(f"worst band margin {req.worst_margin_db:.1f} dB (met: {req.passed})")
