"""LQG with loop transfer recovery on a shaped plant (a tuning aid for issue 13, not shipped).

The McFarlane–Glover controller of :mod:`aris_ctrl.design.loopshaping` is built from the two
Riccati equations of a normalised LQG problem on the shaped plant ``G_s = W2 G`` (``W2`` the
classical isolation loop of a design file) and tends to that LQG controller as ``γ → ∞``.  This
script builds the LQG controller itself, with an effort weight and loop transfer recovery:

    X:  Aᵀ X + X A − X B Bᵀ X / ρ² + Cᵀ C = 0,          F = Bᵀ X / ρ²
    Y:  A Y + Y Aᵀ − Y Cᵀ C Y + q² B Bᵀ + w₀ I = 0,      L = Y Cᵀ

``u = −F x̂``, ``x̂' = A x̂ + B u + L (y_s − C x̂)``, and the loop's controller is ``K = K_lqg (−W2)``
(positive feedback, as every controller of :mod:`aris_ctrl.design.synthesis`).  Where
``σ(G_s)`` is large the full-state loop is ``≈ σ(G_s)/ρ`` (the return-difference identity
``(I + L_F)*(I + L_F) = I + G_s* G_s / ρ²``); ``q² → ∞`` recovers it at the coil commands.
The controller is judged like the shipped designs, on the sampled 1-kHz loop at the nominal
plant and the 16 vertices (``robustness_check.py``).

Run: ``python benchmarks/lqg_on_shaped_plant.py designs/hinf_default.toml --rho2 0.5 --q2 3``
(about 40 s; export ARIS_CTRL_CACHE and OPENBLAS_NUM_THREADS=1 first).

What it found (2026-12-22), with ``hinf_default``'s shaping on its design plant: the nominal
loop is well damped and flat (peak +2.1 to +2.6 dB, least ζ ≥ 0.6, input α ≈ 1.2), but over
the box 10 Hz in roll trades against the input disk margin at the light-rack corner with two
extra samples of delay no better than the NCF step does: ρ² 0.5 with q² 10 / 3 / 1 gave
−60.8 / −58.9 / −56.7 dB at α 0.15 / 0.22 / 0.33 (ρ² 0.3, q² 2: −59.1 dB, α 0.22), where
``hinf_default`` (NCF at 1.02 γ_min) has −60.2 dB at α 0.34.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import control as ct
import numpy as np
import scipy.linalg

sys.path.insert(0, str(Path(__file__).resolve().parent))
import robustness_check as rc  # noqa: E402

from aris_ctrl.design import synthesis as syn  # noqa: E402
from aris_ctrl.design.loop import discretize  # noqa: E402
from aris_ctrl.design.loopshaping import shaped_plant  # noqa: E402
from aris_ctrl.design.methods import method_options, shaping_options  # noqa: E402
from aris_ctrl.design.scaling import balanced  # noqa: E402
from aris_ctrl.design.spec import design_model, design_plant, load_design  # noqa: E402


def lqg_on_shaped_plant(dp, Kc, rho2: float, q2: float, w0: float = 1e-6):
    """``K = K_lqg · Kc`` (normalised signals, positive feedback) for the classical
    controller ``Kc`` (``W2 = −Kc``) of the design plant ``dp``."""
    Gs = balanced(shaped_plant(dp, -Kc))
    A, B, C = (np.asarray(M, float) for M in (Gs.A, Gs.B, Gs.C))
    n, m = B.shape
    X = scipy.linalg.solve_continuous_are(A, B, C.T @ C, rho2 * np.eye(m))
    F = B.T @ X / rho2
    Y = scipy.linalg.solve_continuous_are(A.T, C.T, q2 * B @ B.T + w0 * np.eye(n),
                                          np.eye(C.shape[0]))
    L = Y @ C.T
    K_lqg = ct.ss(A - B @ F - L @ C, L, F, np.zeros((m, C.shape[0])))
    return balanced(K_lqg * Kc)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("design", help="a design file whose [synthesis] holds a classical shaping "
                                   "(method classical, or hinf with loop_shaping)")
    ap.add_argument("--rho2", type=float, default=0.5, help="effort weight ρ²")
    ap.add_argument("--q2", type=float, default=3.0, help="loop transfer recovery q²")
    a = ap.parse_args(argv)
    spec = load_design(a.design)
    method = "classical" if spec.method == "classical" else "hinf"
    shaping = shaping_options(method_options(method, spec.synthesis))
    model = design_model(spec)
    dp = design_plant(spec, rc.linear_model(model), model)
    K = lqg_on_shaped_plant(dp, syn.classical(dp, **shaping).controller, a.rho2, a.q2)
    Kp = dp.to_physical(K)
    Kd = discretize(Kp, spec.sample_time, spec.discretization)
    r = rc.analyse(dp.linear, dp, Kd)
    print(rc.fmt("nominal sampled", r))
    if "T0.1" in r:
        print("   0.1 Hz:", rc.per_axis(r, "T0.1"), "  10 Hz:", rc.per_axis(r, "T10"))
        print("   vertices:", rc.worst(rc.vertices(spec, model, dp, Kp, Kd)))


if __name__ == "__main__":
    main()
