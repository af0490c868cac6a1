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
# # Margins, the uncertainty set and μ
#
# The shipped H∞ design meets its isolation numbers on the nominal plant.  Here are the
# numbers a control engineer checks first: balanced disk margins from
# `control.disk_margins` (loop convention `u = K y`, so `L_in = −K G` at the coil commands),
# the classic gain and phase margins loop at a time, the design file's uncertainty set, and
# the structured singular value of the loop written as an LFT in the real parameters.
# (`aris-design robustness DESIGN.toml` does all of it with more samples and finer grids.)

# %%
import dataclasses
import tempfile
from pathlib import Path

import numpy as np

from aris_ctrl.design import margins as mg
from aris_ctrl.design import robustness as R
from aris_ctrl.design.job import run_design
from aris_ctrl.design.spec import RobustnessSpec, designs_dir, load_design
from aris_ctrl.design.uncertainty import UncertaintySet
from aris_ctrl.report import robustness as RB
from aris_ctrl.report.report import design_figures, failed_checks

# the design job with a small robust step: the nominal margins and 3 quasi-random members of
# the uncertainty set (the design file's default: the 16 vertices and μ)
spec = dataclasses.replace(load_design(designs_dir() / "hinf_default.toml"),
                           robustness=RobustnessSpec(vertices=False, samples=3, mu=False,
                                                     margin_points=40))
rep = run_design(spec, Path(tempfile.mkdtemp()), validate=False)
dp, Kc, Kd = rep.design_plant, rep.controller, rep.controller_d
Gu = R.loop_plant(dp.analysis_plant(), dp)  # coil commands (A) → measurements
for line in failed_checks(rep.figures_of_merit()):
    print("FAILED:", line)

# %% [markdown]
# The transmissibility as the report draws it (`design_figures`): the nominal sampled loop's
# continuous curve, the envelope over the members of the set behind it, the passive plant.

# %%
design_figures(rep)["transmissibility.png"]

# %% [markdown]
# ## Disk margins at the plant input, sampled loop

# %%
m = mg.loop_margins(Gu, Kd, n=80, outputs=False)
mi = m["input"]
print(f"multiloop input α = {mi['alpha']:.3f} at {mi['frequency_hz']:.3g} Hz "
      f"(±{mi['gain_margin_db']:.1f} dB, ±{mi['phase_margin_deg']:.1f}°)")
for lm in m["loops"]:
    print(f"{lm['channel']}: disk α {lm['disk_alpha']:.2f}, GM {lm['gain_margin_db']:.1f} dB, "
          f"PM {lm['phase_margin_deg']:.0f}°")
RB.plot_disk_margins({"sampled": m}, spec.name)
# The multiloop margin can only be smaller than the smallest loop-at-a-time one:
assert m["input"]["alpha"] <= min(lm["disk_alpha"] for lm in m["loops"]) + 1e-9

# %% [markdown]
# ## The uncertainty set
#
# Payload mass and inertia 0.7–1.3 ×, each umbilical's stiffness and damping 0.5–2 ×, coil
# force constant ±10 %, bandwidth ±20 %, 0–2 samples of extra delay, accelerometer scale
# ±2 %, and the operating pose over the rattle space.

# %%
U = UncertaintySet.from_spec(spec)
for p in U.parameters:
    print(f"{p.name:30s} [{p.low:g}, {p.high:g}] {p.unit}")

# %% [markdown]
# ## μ: guaranteed robust stability
#
# Payload mass and the coils' force constant pulled out of the loop as an LFT (each
# component its own real δ).  `1/max μ` is the factor by which that box may grow before
# some member of it is unstable; below 1, some member inside the box is unstable.

# %%
from aris_ctrl.design.spec import design_model  # noqa: E402

model = design_model(spec)
lft = R.parametric_lft(dp, Kc, model, U, parameters=("payload_mass", "coil_force_constant"))
f = np.r_[0.0, np.logspace(-4, 2.5, 10)]
mu = R.mu_analysis(lft, f, performance=False)
print(f"μ peak {mu['rs_peak']:.2f} at {mu['rs_peak_hz']:.3g} Hz → stable for the box × "
      f"{mu['rs_margin']:.2f}")
RB.plot_mu(mu, spec.name)

# %% [markdown]
# The guarantee against a sampled check: raise every coil's gain together until the
# continuous loop goes unstable.  μ (over independent per-coil gains *and* the mass) can
# never promise more than that ray allows.

# %%
from dataclasses import replace  # noqa: E402


def unstable(scale):
    act = replace(dp.actuators, force_per_ampere=dp.actuators.force_per_ampere * scale)
    G = replace(dp, actuators=act).analysis_plant()
    return np.linalg.eigvals(R.close_loop(G, Kc, dp).A).real.max() >= 0


lo, hi = 1.0, 3.0
while not unstable(hi):  # the ray's end must be unstable before it is bisected
    lo, hi = hi, 2 * hi
    assert hi < 1e4, "stable for every coil gain tried"
for _ in range(25):
    mid = 0.5 * (lo + hi)
    lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
coil = next(p for p in lft.parameters if p["name"] == "coil_force_constant")
delta_star = (hi - coil["centre"]) / coil["half_width"]
print(f"all coils {100 * (hi - 1):.1f} % high: unstable; in δ units {delta_star:.2f}"
      f" ≥ μ margin {mu['rs_margin']:.2f}")
assert mu["rs_margin"] <= (hi - coil["centre"]) / coil["half_width"] + 1e-9

# %% [markdown]
# ## Why the first designs did not hold, and why the retuned ones do
#
# The first H∞ loop nearly cancelled the umbilicals' stiffness at DC (positive gap feedback):
# the quasi-static net stiffness was small, so a few per cent of coil gain decided
# stability, the disk margin's minimum sat near 1–10 mHz and μ peaked at ω = 0.  The retuned
# designs raise the rack's apparent mass with acceleration feedback instead (the classical
# loop of `robust_default`, and the shaping of `hinf_default`'s loop-shaping design): a
# coil-gain error then changes the apparent mass, not the sign of the net stiffness.
#
# What remained was 10 Hz in roll.  The stator's rotation reaches the rack through the
# linkages' inertia (roll's passive feedthrough is −45 dB, −42 dB for the light rack), so
# −60 dB needs 15–18 dB of |1 + L| at 10 Hz — with a disk margin ≥ 0.3 at the corner with
# the light rack, the strong coils and two extra samples of delay.  A first-order roll-off
# of the acceleration feedback cannot give both (`benchmarks/roll_10hz_bound.py`: 4.4 dB
# short at best).  `robust_default` shapes it instead: a low-frequency lead 0.1 → 0.9 Hz, a
# second-order roll-off from 3.6 Hz and lead zeros at 31 and 150 Hz that give the phase back
# at the 30–60 Hz crossover.  Below: the two filters, and the sampled loop at the two
# hardest corners of the box with each.

# %%
import matplotlib.pyplot as plt  # noqa: E402

from aris_ctrl.design import synthesis as syn  # noqa: E402
from aris_ctrl.design.classical import acceleration_filter  # noqa: E402
from aris_ctrl.design.loop import discretize  # noqa: E402
from aris_ctrl.design.methods import method_options  # noqa: E402
from aris_ctrl.design.uncertainty import perturb  # noqa: E402

rspec = load_design(designs_dir() / "robust_default.toml")
rrep = run_design(rspec, Path(tempfile.mkdtemp()), validate=False, robustness=False)
rdp, rmodel = rrep.design_plant, design_model(rspec)
shaped = method_options("classical", rspec.synthesis)
first = {k: v for k, v in shaped.items()
         if not k.startswith(("acceleration_zeros", "acceleration_poles"))}
fr = np.logspace(-3, np.log10(500), 400)
g = shaped["acceleration_gain_rotation"]
for label, F in (("first-order roll-off at 4 Hz",
                  acceleration_filter(g, shaped["acceleration_rolloff_hz"])),
                 ("shaped (robust_default)",
                  acceleration_filter(g, 0.0, shaped["acceleration_zeros_hz_rotation"],
                                      shaped["acceleration_poles_hz_rotation"]))):
    plt.loglog(fr, np.abs(F(2j * np.pi * fr)), label=label)
plt.xlabel("Hz"), plt.ylabel("|g F| (commanded per measured roll acceleration)")
plt.legend(), plt.grid(True, which="both", alpha=0.3)
plt.show()

RU = UncertaintySet.from_spec(rspec, rmodel)
h = rspec.sample_time
controllers = {"shaped": rdp.to_physical(syn.classical(rdp, **shaped).controller),
               "first-order": rdp.to_physical(syn.classical(rdp, **first).controller)}
for mass in (0.7, 1.3):
    th = RU.nominal()
    for name, v in (("payload_mass", mass), ("payload_inertia", mass),
                    ("coil_force_constant", 0.9 if mass > 1 else 1.1),
                    ("delay_samples", 2.0), ("umbilical_stiffness_power", 2.0),
                    ("umbilical_stiffness_data", 2.0), ("umbilical_stiffness_coolant", 2.0)):
        th[RU.index(name)] = v
    pp = perturb(rspec, rmodel, th, RU)
    Gc, Gd = R.member_loops(rdp, pp, R.linearize_member(pp), h)
    for label, K in controllers.items():
        mm = R.member_metrics(Gc, Gd, K, discretize(K, h, rspec.discretization), rdp,
                              margin_freqs=np.logspace(-4, np.log10(499), 60),
                              trans_freqs=[1e-3, 10.0])
        coils = th[RU.index("coil_force_constant")]
        print(f"mass and inertia ×{mass}, coils ×{coils}, +2 samples, {label:12s}: roll at "
              f"10 Hz {mm['transmissibility_db']['10'][3]:6.1f} dB, "
              f"input α {mm['input_alpha']:.2f}")
        if label == "shaped":
            assert mm["transmissibility_db"]["10"][3] <= -60 and mm["input_alpha"] >= 0.3
