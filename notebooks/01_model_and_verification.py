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
# # The ARIS nonlinear model and its verification
#
# The Active Rack Isolation System holds the payload rack (the *flotor*) in the station
# (the *stator*) through eight pushrod–arm linkages: 17 moving bodies, 48 joint angles, 42
# velocity constraints, 6 degrees of freedom.  This notebook loads the nominal model file,
# builds the Kane model, and checks it the way the reference (NASA/TM-2004-213552) does:
# against the truth model (the free rack), with energy and linkage closure on top.

# %%
import warnings

import matplotlib.pyplot as plt
import numpy as np

from aris_ctrl.model.reader import load_model
from aris_ctrl.mechanics.plant import build_plant, build_truth
from aris_ctrl.analysis.simulate import Signal, initial_state, simulate, simulate_truth

with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # the reference's eq. 7/8 DCMs are re-orthonormalized
    model = load_model(variant="low").without_umbilicals()
print(model.name, "-", model.n_actuators, "actuators,", model.n_bodies, "bodies,",
      model.n_coordinates, "coordinates")
print(f"rack {model.flotor.mass} slug, links {model.linkage_mass():.3f} slug "
      f"({100 * model.linkage_mass() / model.total_mass():.2f} % of the total)")

# %%
plant = build_plant(model)
truth = build_truth(model)
A_rs = np.array(plant.constraint_matrix(np.zeros(48)))
print("A_rs:", A_rs.shape, " rank", np.linalg.matrix_rank(A_rs))

# %% [markdown]
# ## Figure 2: 1 lbf constant, along F1, at 0.5 ft along F1, F2, F3
#
# The nonlinear model follows the truth model until a linkage reaches full extension; the
# simulator stops there and says which linkage, when and where.

# %%
t = np.linspace(0, 10, 501)
inputs = {"fd_x": Signal.constant(1.0)}
k_low = np.full(48, 0.001)
nl = simulate(plant, t, inputs, stiffness=k_low)
tr = simulate_truth(truth, t, inputs)
print(nl.event)
n = len(nl.t)
dev = np.abs(nl.r - tr.r[:n]).max() / np.abs(tr.r[:n]).max()
print(f"largest deviation from the truth model: {100 * dev:.2f} % of the peak")
print(f"largest chain-closure error: {nl.closure.max():.2e} ft")

fig, ax = plt.subplots(figsize=(7, 3.5))
ax.plot(tr.t, tr.r[:, 0], "--", label="truth x")
ax.plot(nl.t, nl.r[:, 0], label="nonlinear x")
ax.axvline(nl.event.time, color="k", ls=":")
ax.set(xlabel="time (s)", ylabel="CoM displacement (ft)", xlim=(0, 6))
ax.legend()

# %% [markdown]
# ## Energy is conserved
#
# No damping, no input, moderate springs, a perturbed start: kinetic + spring energy is
# constant to the integrator's tolerance.

# %%
x0 = initial_state(r=(0.04, -0.03, 0.02), theta=(0.02, 0.015, -0.02), v=(0.02, 0.01, -0.015))
run = simulate(plant, np.linspace(0, 10, 201), {}, x0=x0, stiffness=1.0,
               integrator_options={"reltol": 1e-12, "abstol": 1e-14})
drift = np.abs(run.energy - run.energy[0]).max() / run.energy[0]
print(f"relative energy drift over 10 s: {drift:.1e}")
assert drift < 1e-9
