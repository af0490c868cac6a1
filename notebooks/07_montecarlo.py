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
# # Monte-Carlo campaign on the nonlinear closed loop (Dask)
#
# The last question before flight is statistical: over the racks, umbilicals and loop
# timings the design will meet, how often does it miss a requirement, and where?
# `aris-design montecarlo DESIGN.toml --samples N` answers it by running the nonlinear
# closed loop once per sample of the design's `[uncertainty]`, on a Dask cluster (a local
# one by default).  Here a tiny campaign of the H∞ design: 4 samples, dwells at 10 and
# 100 Hz, a 1-s broadband run, on a `LocalCluster` of two worker processes.  The payload and
# umbilicals are kept nominal to keep this notebook quick (each perturbed model is a new
# plant); the coils, the loop delay, the accelerometer scale and the operating pose vary,
# the delay over the default range of 0–2 extra sample periods.

# %%
import re
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from aris_ctrl.design import montecarlo as mc
from aris_ctrl.mechanics.plant_cache import load_or_build
from aris_ctrl.design.spec import design_model, designs_dir, load_design
from aris_ctrl.design.job import run_design

work = Path(tempfile.mkdtemp(prefix="aris-mc-notebook-"))
text = (designs_dir() / "hinf_default.toml").read_text()
text = text.replace('model = "../models/', f'model = "{designs_dir().parent}/models/')
text = re.sub(r"(?m)^frequencies_hz = .*$", "frequencies_hz = [10.0, 100.0]", text)
text = re.sub(r"(?m)^duration_s = .*$", "duration_s = 1.0", text)
text += """
[uncertainty]
payload_mass = [1.0, 1.0]
payload_inertia = [1.0, 1.0]
umbilical_stiffness = [1.0, 1.0]
umbilical_damping = [1.0, 1.0]
delay_samples = [0.0, 2.0]
"""
design = work / "hinf_mc.toml"
design.write_text(text)
spec = load_design(design)
plant = load_or_build(design_model(spec))          # the model cache the workers load from
rep = run_design(design, out_dir=work / "out", validate=False, plant=plant, robustness=False)
print("gain file:", rep.files[0])

# %% [markdown]
# ## The campaign
#
# Every sample is written to `out/samples/` as soon as it finishes; interrupting the
# campaign keeps them, and `resume=True` (`--resume`) runs only the missing ones.

# %%
out = work / "campaign"
res = mc.run_campaign(design, 4, out, seed=1, workers=2, progress=False)
print(f"{res.engine}: {len(res.ran)} samples in {res.wall_s:.1f} s, failed: {res.failed}")
summary = mc.write_summary(out)
print(mc.summary_text(summary))

# %% [markdown]
# ## The records, with pandas
#
# One row per sample: the parameter vector (`p_…`), the transmissibility per frequency and
# axis (`T_db_…`), the margins, the status and the timings.

# %%
df = pd.read_parquet(out / "samples").sort_values("index")
params = [c for c in df.columns if c.startswith("p_")]
df[["index", "status", "p_delay_samples", "p_coil_force_constant", "worst_band_margin_db",
    "max_gap_ft", "max_force_lbf", "min_transmission", "wall_s"]]

# %% [markdown]
# ## Transmissibility envelope and failures
#
# The envelope over the samples that ran through, per axis; and the worst ISS band margin
# against the loop delay — a delay beyond about 1.2 sample periods destabilises this
# design's sampled loop (the linear sampled loop's spectral radius exceeds 1), and the
# nonlinear runs diverge: failed samples, reported with the command that re-runs each.

# %%
freqs = mc.read_manifest(out)["frequencies_hz"]
ok = df[df.status == "ok"]
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
for a in mc.AXES:
    T = ok[[f"T_db_{f:g}Hz_{a}" for f in freqs]].to_numpy()
    if len(T):
        ax1.fill_between(freqs, T.min(axis=0), T.max(axis=0), alpha=0.25)
        ax1.semilogx(freqs, np.median(T, axis=0), "o-", ms=3, label=a)
ax1.set_xlabel("frequency, Hz")
ax1.set_ylabel("transmissibility, dB")
ax1.legend(fontsize=8)
ax1.grid(True, which="both", alpha=0.3)
bad = df[df.status != "ok"]
ax2.plot(ok.p_delay_samples, ok.worst_band_margin_db, "o", label="ran through")
for d in bad.p_delay_samples:
    ax2.axvline(d, color="r", ls=":", label="diverged")
ax2.axhline(0.0, color="k", lw=0.8)
ax2.set_xlabel("extra loop delay, sample periods")
ax2.set_ylabel("worst ISS band margin, dB")
ax2.legend(fontsize=8)
fig.tight_layout()

# %%
for f in summary["failed"]:
    print(f"sample {f['index']}: {'; '.join(f['why'])}\n  {f['command']}")
print("plots written by the campaign:", *summary["plots"], sep="\n  ")
