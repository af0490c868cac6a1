"""Robustness figures of a design file (a tuning tool, not a test): margins, poles and
transmissibility of the linear loop at the nominal plant and at vertices of the uncertainty box.

For a design file it synthesises the controller (as ``run_design`` does), then reports

* balanced disk margins (``control.disk_margins``, skew 0), multiloop, at the coil commands
  (``L_in = -K G``) and at the 17 measurements (``L_out = -G K``) — the controller maps
  measurements to coil currents, ``u = K y``;
* classic gain and phase margins loop at a time at each coil (the others closed);
* the slowest closed-loop pole (largest real part, 1/s) and the smallest damping ratio
  (sampled loop: ``s = ln z / T``);
* the transmissibility (stator -> flotor acceleration, per axis) at 0.001, 0.1 and 10 Hz and
  its peak on a dense grid (1e-4 Hz to Nyquist);

for the continuous loop (continuous controller, no delay) and for the sampled loop (the
1-kHz Tustin controller on the zero-order-hold plant), and with ``--vertices`` the sampled
loop at the vertices of the box: rack mass and inertia 0.7/1.3x, umbilical stiffness (and
damping, ``--full``: independently) 0.5/2x, coil force constant 0.9/1.1x (a scaling of the
controller's output), extra loop delay 0/2 samples on the commands, and with ``--full`` coil
bandwidth 0.8/1.2x and accelerometer scale 0.98/1.02x.  The perturbed plants are the
nonlinear model rebuilt from an ``aris_ctrl.model.data.Model`` changed with
``dataclasses.replace`` and
linearized exactly.  ``--single`` changes one factor at a time.  ``--poses`` linearizes at
+-0.02 ft / +-0.01 rad off home (at rest, not an equilibrium: the loop's Jacobian there).

``--set KEY=VALUE`` overrides a ``[synthesis]`` key (e.g. ``--set
'acceleration_poles_hz_rotation=[0.9, 3.6, 3.6]'``), ``--weight FIELD=VALUE`` a field of
:class:`aris_ctrl.design.plant.Weights` (e.g. ``--weight accel_rolloff_order=2``): the
variants the design files' comments and the README quote.

Run: ``python benchmarks/robustness_check.py designs/hinf_default.toml --vertices``
(about a minute; export ARIS_CTRL_CACHE and OPENBLAS_NUM_THREADS=1 first).

``--lqg-scipy``: where ``control.lqr`` raises slycot's "computed solution may be inaccurate"
(sg02ad on some machines), solve the LQG Riccati equations with SciPy on a balanced
realisation instead (``scipy.linalg.matrix_balance``); the controller is the same
H2-optimal one.
"""
from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import sys
import time

import control as ct
import numpy as np
import scipy.linalg

from aris_ctrl.analysis.linearize import linear_matrices, operating_point, output_names
from aris_ctrl.conventions import STATE_NAMES
from aris_ctrl.design import synthesis as syn
from aris_ctrl.design.loop import discretize
from aris_ctrl.design.methods import method_options
from aris_ctrl.design.plant import build_design_plant
from aris_ctrl.design.spec import design_model, design_plant, load_design
from aris_ctrl.mechanics.plant_cache import load_or_build

AXES = ("x", "y", "z", "roll", "pitch", "yaw")
ACC = ("acc_x", "acc_y", "acc_z", "alpha_x", "alpha_y", "alpha_z")
STATOR = ("as_x", "as_y", "as_z", "als_x", "als_y", "als_z")

_PLANTS = {}


def scaled_model(model, mass=1.0, k_umb=1.0, c_umb=1.0):
    fl = dataclasses.replace(model.flotor, mass=model.flotor.mass * mass,
                             inertia=model.flotor.inertia * mass)
    umb = tuple(dataclasses.replace(u, stiffness=u.stiffness * k_umb, damping=u.damping * c_umb)
                for u in model.umbilicals)
    return dataclasses.replace(model, flotor=fl, umbilicals=umb)


def linear_model(model, x0=None):
    key = (model.flotor.mass, float(np.trace(model.flotor.inertia)),
           tuple((u.stiffness, u.damping) for u in model.umbilicals),
           None if x0 is None else tuple(np.round(x0, 9)))
    if key in _PLANTS:
        return _PLANTS[key]
    plant = load_or_build(model)
    k = np.concatenate([lk.stiffness for lk in model.linkages])
    c = np.concatenate([lk.damping for lk in model.linkages])
    op = operating_point(plant, x0, stiffness=k, damping=c, dist_point=(0.0, 0.0, 0.0))
    A, B, C, D, _ = linear_matrices(plant, op)
    G = ct.ss(A, B, C, D, states=list(STATE_NAMES), inputs=list(plant.input_names),
              outputs=list(output_names(plant)))
    _PLANTS[key] = G
    return G


def with_acc(G, spec, model):
    """The linear model with the acceleration outputs (via the design plant builder)."""
    return build_design_plant(G, model, spec.actuators, spec.sensors, spec.disturbance,
                              spec.weights).linear


# ----------------------------------------------------------------------------- synthesis
def _balance(A):
    _, (sc, _p) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    return sc


def lqg_balanced(dp):
    """syn.lqg's controller, with the Riccati equations solved on a balanced realisation."""
    A, B1, B2, C1, C2, D11, D12, D21, D22 = (dp.blocks()[k] for k in (
        "A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22"))
    sc = _balance(A)
    Ti, T = np.diag(1 / sc), np.diag(sc)
    Ab, B1b, B2b, C1b, C2b = Ti @ A @ T, Ti @ B1, Ti @ B2, C1 @ T, C2 @ T
    Q, R, N = C1b.T @ C1b, D12.T @ D12, C1b.T @ D12
    K, S, _ = ct.lqr(Ab, B2b, Q, R, N, method='scipy')
    cross = B1b @ D21.T
    Pf, _, G = ct.care(Ab.T, C2b.T, B1b @ B1b.T, D21 @ D21.T, cross, method='scipy')
    L = G.T
    Ak = Ab - B2b @ K - L @ C2b + L @ D22 @ K
    return ct.ss(Ak, L, -K, np.zeros((dp.ncon, dp.nmeas)))


LQG_SCIPY = False


def synthesize(spec, dp):
    if spec.method == "lqg" and LQG_SCIPY:
        return lqg_balanced(dp), "lqg (SciPy Riccati, balanced)"
    r = syn.synthesize(dp, spec.method, **method_options(spec.method, spec.synthesis))
    return r.controller, f"{spec.method} gamma={r.hinf:.3g}"


def design(path, weights_override=None, **spec_over):
    spec = load_design(path)
    if weights_override:
        spec = dataclasses.replace(spec, weights=dataclasses.replace(spec.weights,
                                                                     **weights_override))
    if spec_over:
        spec = dataclasses.replace(spec, **spec_over)
    model = design_model(spec)
    G = linear_model(model)
    dp = design_plant(spec, G, model)
    t = time.time()
    K, how = synthesize(spec, dp)
    Kc = dp.to_physical(K)
    Kd = discretize(Kc, spec.sample_time, spec.discretization)
    return spec, model, dp, Kc, Kd, f"{how} ({time.time() - t:.1f} s, {K.nstates} states)"


# ----------------------------------------------------------------------------- loops
def open_loop(Gacc, dp, kf_s=1.0, bw_s=1.0, acc_s=1.0):
    """Inputs [as (6), i_cmd (n)], outputs [acc (6), measurements (17)], coil lags in."""
    ins, outs = list(Gacc.input_labels), list(Gacc.output_labels)
    n = dp.n_act
    fi = [ins.index(f"f_act{k + 1}") for k in range(n)]
    si = [ins.index(s) for s in STATOR]
    mi = [outs.index(m) for m in dp.measurement_names]
    ai = [outs.index(a) for a in ACC]
    A, B, C, D = Gacc.A, Gacc.B, Gacc.C, Gacc.D
    act = dp.actuators
    wc, kf = act.omega * bw_s, act.force_per_ampere * kf_s
    nx = A.shape[0]
    Ao = np.block([[A, B[:, fi]], [np.zeros((n, nx)), -wc * np.eye(n)]])
    Bo = np.block([[B[:, si], np.zeros((nx, n))], [np.zeros((n, 6)), wc * kf * np.eye(n)]])
    sy = np.ones(len(mi))
    nh = sum(1 for m in dp.measurement_names if not m.startswith("gap"))
    sy[:nh] = acc_s
    Cm = np.hstack([C[mi], D[np.ix_(mi, fi)]]) * sy[:, None]
    Ca = np.hstack([C[ai], D[np.ix_(ai, fi)]])
    Co = np.vstack([Ca, Cm])
    Do = np.block([[D[np.ix_(ai, si)], np.zeros((6, n))],
                   [D[np.ix_(mi, si)] * sy[:, None], np.zeros((len(mi), n))]])
    return ct.ss(Ao, Bo, Co, Do)


def delay_block(n, d, dt):
    """n channels of d-sample delay (discrete) or a 3rd-order Pade of d s (continuous)."""
    if d == 0:
        return ct.ss(np.zeros((0, 0)), np.zeros((0, n)), np.zeros((n, 0)), np.eye(n),
                     dt=dt if dt else 0)
    if dt:
        A = np.diag(np.ones(d - 1), -1)
        B = np.zeros((d, 1))
        B[0, 0] = 1
        C = np.zeros((1, d))
        C[0, -1] = 1
        one = ct.ss(A, B, C, 0, dt=dt)
    else:
        num, den = ct.pade(d, 3)
        one = ct.ss(ct.tf(num, den))
    return ct.append(*([one] * n))


def loop(Gacc, dp, K, kf_s=1.0, bw_s=1.0, acc_s=1.0, delay=0):
    """(P with delay) for controller K (continuous: delay in s, Pade; discrete: samples)."""
    P = open_loop(Gacc, dp, kf_s, bw_s, acc_s)
    dt = K.dt if K.dt not in (0, None) else 0
    n = dp.n_act
    if dt:
        P = ct.sample_system(P, dt, method="zoh")
    if delay:
        Dl = delay_block(n, delay, dt)
        I6 = ct.ss(np.zeros((0, 0)), np.zeros((0, 6)), np.zeros((6, 0)), np.eye(6), dt=dt)
        P = P * ct.append(I6, Dl)
    return P


def _frd(sys, w):
    return sys.frequency_response(w).frdata  # (out, in, nf)


def disk_alpha(L, w):
    dm, _, _ = ct.disk_margins(L, w, skew=0.0, returnall=True)
    k = int(np.argmin(dm))
    return float(dm[k]), float(w[k] / 2 / np.pi)


def loop_at_a_time(P, K, w):
    """Classic gain (dB, the smaller of up/down) and phase (deg) margins per coil."""
    n = K.noutputs
    Pyu = P[6:, 6:]
    H = _frd(K * Pyu, w)  # c = K G u
    out = []
    for i in range(n):
        li = np.empty(len(w), complex)
        E = np.eye(n)
        E[i, i] = 0
        for k in range(len(w)):
            Hk = H[:, :, k]
            # c = Hk (E c + e_i r) -> c = (I - Hk E)^-1 Hk e_i r
            ci = np.linalg.solve(np.eye(n) - Hk @ E, Hk[:, i])[i]
            li[k] = -ci
        out.append(siso_margins(li))
    return out


def siso_margins(l):
    """Smallest gain margin (dB, both directions) and phase margin of a negative-feedback
    loop gain sampled on a grid: crossings of |l| = 1 and of the negative real axis."""
    mag = np.abs(l)
    pm = math.inf
    for k in range(len(l) - 1):
        if (mag[k] - 1) * (mag[k + 1] - 1) <= 0 and mag[k] != mag[k + 1]:
            t = (1 - mag[k]) / (mag[k + 1] - mag[k])
            z = l[k] + t * (l[k + 1] - l[k])
            pm = min(pm, 180.0 - abs(math.degrees(np.angle(z))))
    gm = math.inf
    for k in range(len(l) - 1):
        a, b = l[k], l[k + 1]
        if a.imag * b.imag <= 0 and a.imag != b.imag:
            t = -a.imag / (b.imag - a.imag)
            re = a.real + t * (b.real - a.real)
            if re < 0:
                gm = min(gm, abs(20 * math.log10(-re)))
    return gm, pm


def poles(CL):
    ev = np.linalg.eigvals(CL.A)
    if CL.dt not in (0, None):
        ev = np.log(ev.astype(complex)) / CL.dt
    re = ev.real
    wn = np.abs(ev)
    zeta = np.where(wn > 1e-12, -re / np.maximum(wn, 1e-300), 1.0)
    return float(re.max()), float(zeta.min()), ev


def analyse(Gacc, dp, K, *, kf_s=1.0, bw_s=1.0, acc_s=1.0, delay=0, margins=True,
            output_margin=True, nw=160):
    P = loop(Gacc, dp, K, kf_s, bw_s, acc_s, delay)
    dt = K.dt if K.dt not in (0, None) else 0
    fmax = 0.5 / dt * 0.999 if dt else 500.0
    # coil gain error enters as a scaling of the controller's output: kf_s already in P
    CL = P.lft(K, nu=K.noutputs, ny=K.ninputs)
    mre, mz, ev = poles(CL)
    res = {"max_re": mre, "min_zeta": mz}
    # damping of poles faster than the coils' sampling: ignore the trivial ones
    if mre >= 0:
        res["unstable"] = True
        return res
    fd = np.logspace(-4, math.log10(fmax), 2500)
    T = _frd(CL, 2 * np.pi * fd)
    Tii = np.abs(np.stack([T[i, i, :] for i in range(6)], axis=1))
    db = 20 * np.log10(Tii)
    res["peak_db"] = float(db.max())
    res["peak_where"] = (AXES[int(np.argmax(db.max(axis=0)))], float(fd[np.argmax(db.max(axis=1))]))
    for f in (0.001, 0.1, 10.0):
        Tf = _frd(CL, np.array([2 * np.pi * f]))
        v = 20 * np.log10(np.abs(np.array([Tf[i, i, 0] for i in range(6)])))
        res[f"T{f:g}"] = v
    if margins:
        w = 2 * np.pi * np.logspace(-4, math.log10(fmax), nw)
        Pyu = P[6:, 6:]
        Lin = -K * Pyu
        res["alpha_in"] = disk_alpha(Lin, w)
        if output_margin:
            Lout = -Pyu * K
            res["alpha_out"] = disk_alpha(Lout, w)
        lat = loop_at_a_time(P, K, np.logspace(-4, math.log10(fmax), 3000) * 2 * np.pi)
        res["lat_gm"] = min(g for g, _ in lat)
        res["lat_pm"] = min(p for _, p in lat)
        res["lat"] = lat
    return res


def fmt(name, r):
    if r.get("unstable"):
        return f"{name:34s} UNSTABLE max Re {r['max_re']:+.4f}"
    s = f"{name:34s} Re {r['max_re']:+.4f} z {r['min_zeta']:.3f} pk {r['peak_db']:+5.1f}"
    s += f" @{r['peak_where'][1]:.3g}Hz/{r['peak_where'][0]}"
    s += (f" | .001 {max(abs(r['T0.001'])):.2f} | .1 {r['T0.1'].max():6.1f}"
          f" | 10 {r['T10'].max():6.1f}")
    if "alpha_in" in r:
        s += f" | a_in {r['alpha_in'][0]:.3f}@{r['alpha_in'][1]:.3g}"
        if "alpha_out" in r:
            s += f" a_out {r['alpha_out'][0]:.3f}@{r['alpha_out'][1]:.3g}"
        s += f" | lat {r['lat_gm']:.1f}dB {r['lat_pm']:.0f}deg"
    return s


def per_axis(r, key):
    return " ".join(f"{v:6.1f}" for v in r[key])


def vertices(spec, model, dp, Kc, Kd, full=False, margins=True):
    """Sampled loop at vertices of mass x umbilical k x umbilical c x coil gain x bandwidth
    x delay x accelerometer scale (full) or a reduced set."""
    rows = []
    mass = (0.7, 1.3)
    ku = (0.5, 2.0)
    cu = (0.5, 2.0) if full else (1.0,)
    kf = (0.9, 1.1)
    bw = (0.8, 1.2) if full else (1.0,)
    dl = (0, 2) if full else (0, 2)
    acc = (0.98, 1.02) if full else (1.0,)
    for m, k, c in itertools.product(mass, ku, cu):
        Gv = with_acc(linear_model(scaled_model(model, m, k, c)), spec, model)
        for f, b, d, a in itertools.product(kf, bw, dl, acc):
            r = analyse(Gv, dp, Kd, kf_s=f, bw_s=b, acc_s=a, delay=d, margins=margins,
                        output_margin=False, nw=80)
            rows.append(((m, k, c, f, b, d, a), r))
    return rows


def poses(spec, model, dp, Kd):
    rows = []
    for a in range(6):
        for sgn in (-1, 1):
            x0 = np.zeros(12)
            x0[a] = sgn * (0.02 if a < 3 else 0.01)
            Gv = with_acc(linear_model(model, x0), spec, model)
            rows.append(((AXES[a], x0[a]), analyse(Gv, dp, Kd, margins=False)))
    return rows


def worst(rows):
    ok = [r for _, r in rows if not r.get("unstable")]
    bad = [(p, r) for p, r in rows if r.get("unstable")]
    out = {"n": len(rows), "unstable": len(bad)}
    if bad:
        out["unstable_at"] = bad[0][0]
    if ok:
        out["max_re"] = max((r["max_re"], p) for p, r in rows if not r.get("unstable"))
        out["min_zeta"] = min((r["min_zeta"], p) for p, r in rows if not r.get("unstable"))
        out["peak_db"] = max((r["peak_db"], p) for p, r in rows if not r.get("unstable"))
        out["T0.1"] = max((r["T0.1"].max(), p) for p, r in rows if not r.get("unstable"))
        out["T10"] = max((r["T10"].max(), p) for p, r in rows if not r.get("unstable"))
        out["T0.001"] = max((np.abs(r["T0.001"]).max(), p) for p, r in rows
                            if not r.get("unstable"))
        if "alpha_in" in ok[0]:
            out["alpha_in"] = min((r["alpha_in"][0], p) for p, r in rows
                                  if not r.get("unstable"))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("design")
    ap.add_argument("--vertices", action="store_true")
    ap.add_argument("--full", action="store_true")
    ap.add_argument("--poses", action="store_true")
    ap.add_argument("--single", action="store_true")
    ap.add_argument("--no-cont", action="store_true")
    ap.add_argument("--lqg-scipy", action="store_true")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a [synthesis] key (VALUE in JSON: 9.5, [0.1, 31, 150], "
                         "true); repeatable")
    ap.add_argument("--weight", action="append", default=[], metavar="FIELD=VALUE",
                    help="override a field of aris_ctrl.design.plant.Weights (JSON: 2, 3.6); "
                         "repeatable")
    a = ap.parse_args(argv)
    global LQG_SCIPY
    LQG_SCIPY = a.lqg_scipy
    t0 = time.time()
    spec_over, weights = {}, {}
    if a.set:
        synthesis = dict(load_design(a.design).synthesis)
        for item in a.set:
            key, _, value = item.partition("=")
            v = json.loads(value)
            synthesis[key] = tuple(float(x) for x in v) if isinstance(v, list) else v
        spec_over["synthesis"] = synthesis
    for item in a.weight:
        key, _, value = item.partition("=")
        weights[key] = json.loads(value)
    spec, model, dp, Kc, Kd, how = design(a.design, weights or None, **spec_over)
    print(spec.name, how)
    Gacc = dp.linear
    if not a.no_cont:
        rc = analyse(Gacc, dp, Kc)
        print(fmt("nominal continuous", rc))
    rd = analyse(Gacc, dp, Kd)
    print(fmt("nominal sampled", rd))
    if "T0.1" in rd:
        print("   0.1 Hz per axis:", per_axis(rd, "T0.1"), "  10 Hz:", per_axis(rd, "T10"))
        print("   loop-at-a-time (gm dB, pm deg):",
              " ".join(f"{g:.1f}/{p:.0f}" for g, p in rd["lat"]))
    if a.poses:
        rows = poses(spec, model, dp, Kd)
        for p, r in rows:
            print(fmt(f"pose {p[0]} {p[1]:+g}", r))
        print("poses worst:", worst(rows))
    if a.single:
        for m, k, c, f, d in [(0.7, 1, 1, 1, 0), (1.3, 1, 1, 1, 0), (1, 0.5, 0.5, 1, 0),
                              (1, 2, 2, 1, 0), (1, 1, 1, 0.9, 0), (1, 1, 1, 1.1, 0),
                              (1, 1, 1, 1.2, 0), (1, 1, 1, 1, 1), (1, 1, 1, 1, 2)]:
            Gv = with_acc(linear_model(scaled_model(model, m, k, c)), spec, model)
            r = analyse(Gv, dp, Kd, kf_s=f, delay=d, margins=False)
            print(fmt(f"mass {m} umb {k} coil {f} delay {d}", r))
    if a.vertices:
        rows = vertices(spec, model, dp, Kc, Kd, full=a.full)
        w = worst(rows)
        for k, v in w.items():
            print(f"   worst {k}: {v}")
    print(f"({time.time() - t0:.0f} s)")


if __name__ == "__main__":
    main(sys.argv[1:])
