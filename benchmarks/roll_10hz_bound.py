"""What 10 Hz in roll over the uncertainty box asks of the loop (issue 13, a tuning aid).

A single-axis abstraction of the roll loop at 1–1000 Hz: the commanded roll acceleration
reaches the measured one through a flat gain ``g = k_F / m`` (coil force constant 0.9–1.1,
rack mass and inertia 0.7–1.3: g from 0.69 to 1.57), the loop's delay ``τ`` (the zero-order
hold's half sample, 0.5 ms, plus 0–2 extra samples at 1 kHz) and the coils' first-order lag
(300 Hz ± 20 %).  The stator's rotation reaches the rack through the linkages' inertia — the
passive plant's direct feedthrough, −41.9 / −44.95 / −47.2 dB in roll at 10 Hz for 0.7 / 1 /
1.3 × the mass (measured on the linear model) — so −60 dB needs ``|S(10 Hz)| ≤ −18.1 / −15.0
/ −12.8 dB``.  For a controller shape ``C(s)`` the script finds, by differential evolution
(scipy.optimize), the parameters that maximise the smallest margin to that need over the
corners, subject to a balanced disk margin ``α = 1 / max |S − ½| ≥ alpha`` at every corner
(and ≥ 0.5 at the nominal plant), with Nyquist stability checked on the sampled curve:

* ``classical``: ``C = g_a ω_a/(s + ω_a)`` (the acceleration feedback of
  :mod:`aris_ctrl.design.classical`, first-order roll-off);
* ``shaped``: ``C = k (1 + s/z₁)(1 + s/z₂)/((1 + s/p₁)(1 + s/p₂)(1 + s/p₃))``.

The result is then checked independently: each corner (and the mid points) closed with a
degree-8 Padé delay, its poles, and ``control.disk_margins``.

Run: ``python benchmarks/roll_10hz_bound.py --structure classical`` (about a minute).

What it found (2026-12-18): with ``robust_default``'s first-order roll-off the best any
(g, roll-off) reaches with α ≥ 0.3 at every corner is 4.4 dB short of −60 dB (g = 11.5,
3.3 Hz: roll −55.6 dB at the worst corner; the shipped g = 9, 4 Hz: −55.1, as measured on the
full model).  It is the structure, not the delay: a loop rolled off at second order from
~3.6 Hz with lead zeros at 31 and 150 Hz (conditionally stable, crossover 33–63 Hz,
|L(10 Hz)| ≈ 11) meets −60 dB at every corner with 3.0 dB to spare and α ≥ 0.306 (nominal α
1.18), checked on 81 members with a degree-8 Padé delay and ``control.disk_margins``.  The
single-axis model ignores the cross-axis coupling and the low frequencies.

Since 2026-12-21 that shaping is in :mod:`aris_ctrl.design.classical`
(``acceleration_zeros_hz*``/``acceleration_poles_hz*``, :func:`~aris_ctrl.design.classical.
acceleration_filter`) and ``designs/robust_default.toml`` uses it on all six axes, with a
low-frequency lead 0.1 → 0.9 Hz in front so that the DC gain (and with it the slow modes'
damping) stays where the first-order design had it: on the full model's sampled loop its
worst corner reaches −63.2 dB in roll at 10 Hz with input α ≥ 0.52
(``tests/test_classical.py::test_robust_default_meets_10hz_roll_at_its_worst_corners``).
"""
from __future__ import annotations

import argparse
import itertools
import math

import control as ct
import numpy as np
from scipy.optimize import differential_evolution

PASSIVE_ROLL_10HZ_DB = {0.7: -41.9, 1.0: -44.95, 1.3: -47.2}
F = np.logspace(-1, math.log10(3000), 500)
F[np.argmin(abs(F - 10))] = 10.0
I10 = int(np.argmin(abs(F - 10)))


def corners(mid=False):
    ms, kfs, ds, fcs = ((0.7, 1.3), (0.9, 1.1), (0, 2), (240.0, 360.0))
    if mid:
        ms, kfs, ds, fcs = ((0.7, 1.0, 1.3), (0.9, 1.0, 1.1), (0, 1, 2), (240.0, 300.0, 360.0))
    return [(m, kf, 0.5e-3 + d * 1e-3, fc) for m, kf, d, fc in itertools.product(ms, kfs, ds, fcs)]


NOMINAL = (1.0, 1.0, 0.5e-3, 300.0)


def controller(structure, p, s):
    q = np.exp(p)
    if structure == "classical":
        return q[0] / (1 + s / q[1])
    k, z1, z2, p1, p2, p3 = q
    return k * (1 + s / z1) * (1 + s / z2) / ((1 + s / p1) * (1 + s / p2) * (1 + s / p3))


def loop(structure, p, c, s):
    m, kf, tau, fc = c
    return controller(structure, p, s) * kf / m * np.exp(-s * tau) / (1 + s / (2 * np.pi * fc))


def _stable(L):
    z = 1 + np.r_[np.conj(L[::-1]), L]
    ang = np.unwrap(np.angle(z))
    return abs(ang[-1] - ang[0]) < np.pi


def evaluate(structure, p):
    """(smallest 10-Hz margin over the corners, dB; smallest α; α at the nominal plant), or
    None when a corner is unstable."""
    s = 2j * np.pi * F
    m10, a_min, a_nom = math.inf, math.inf, math.inf
    for c in corners() + [NOMINAL]:
        L = loop(structure, p, c, s)
        if not _stable(L):
            return None
        S = 1 / (1 + L)
        a = 1 / np.max(np.abs(S - 0.5))
        m10 = min(m10, -60 - PASSIVE_ROLL_10HZ_DB[c[0]] - 20 * math.log10(abs(S[I10])))
        if c is NOMINAL:
            a_nom = a
        else:
            a_min = min(a_min, a)
    return m10, a_min, a_nom


def best(structure, alpha, seed=1):
    def cost(p):
        r = evaluate(structure, p)
        if r is None:
            return 1e3
        m10, a, a_nom = r
        return -m10 + 1e3 * (max(0.0, alpha - a) + max(0.0, 0.5 - a_nom))
    lw, hw = math.log(2 * np.pi * 0.1), math.log(2 * np.pi * 3000)
    n = 1 if structure == "classical" else 5
    bounds = [(math.log(0.1), math.log(200))] + [(lw, hw)] * n
    return differential_evolution(cost, bounds, seed=seed, maxiter=80, popsize=15,
                                  tol=1e-8, polish=False).x


def check(structure, p):
    """Every corner and mid point closed with a degree-8 Padé delay: all stable?, the worst
    10-Hz margin (dB), the smallest control.disk_margins α."""
    sv = ct.tf("s")
    w = 2 * np.pi * np.logspace(-1, math.log10(3000), 3000)
    q = np.exp(p)
    if structure == "classical":
        C = q[0] / (1 + sv / q[1])
    else:
        C = q[0] * (1 + sv / q[1]) * (1 + sv / q[2]) / (
            (1 + sv / q[3]) * (1 + sv / q[4]) * (1 + sv / q[5]))
    ok, m10, amin = True, math.inf, math.inf
    for m, kf, tau, fc in corners(mid=True):
        num, den = ct.pade(tau, 8)
        L = C * kf / m * ct.tf(num, den) / (1 + sv / (2 * np.pi * fc))
        ok &= bool(np.all(np.linalg.eigvals(ct.feedback(ct.ss(L), 1).A).real < 0))
        amin = min(amin, float(ct.disk_margins(L, w, skew=0.0)[0]))
        S10 = abs(1 / (1 + L(2j * np.pi * 10.0)))
        m10 = min(m10, -60 - PASSIVE_ROLL_10HZ_DB[m] - 20 * math.log10(S10))
    return ok, m10, amin


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--structure", choices=("classical", "shaped"), default="classical")
    ap.add_argument("--alpha", type=float, default=0.3)
    a = ap.parse_args(argv)
    p = best(a.structure, a.alpha)
    m10, amin, anom = evaluate(a.structure, p)
    hz = np.exp(p[1:]) / 2 / np.pi
    print(f"{a.structure}, α ≥ {a.alpha}: gain {np.exp(p[0]):.4g}, corner frequencies (Hz) "
          f"{np.round(hz, 2).tolist()}")
    print(f"  worst-corner margin to −60 dB in roll at 10 Hz: {m10:+.2f} dB "
          f"(≥ 0: met everywhere); smallest α {amin:.3f}, nominal α {anom:.3f}")
    ok, m10c, ac = check(a.structure, p)
    print(f"  check (81 members, Padé-8, control.disk_margins): stable {ok}, margin "
          f"{m10c:+.2f} dB, α ≥ {ac:.3f}")


if __name__ == "__main__":
    main()
