"""Run a discrete-time step function over many samples in chunks of one ``mapaccum``.

CasADi's ``Function.mapaccum(name, N)`` builds a tower of nested loops whose construction
cost jumps with N (a 100 000-step ``mapaccum`` took 6.8 s to build here, one of 99 999 steps
0.85 s), and it is rebuilt for every run length.  :func:`run_chunked` builds the
``mapaccum`` for at most ``chunk`` steps once per step function (kept in a small cache keyed
by the function and the length) and calls it ``⌈N / chunk⌉`` times, carrying the state from
one chunk to the next: the same arithmetic, sample by sample, as one long ``mapaccum``.

The step may return more than the next state: further outputs (a record of the sample —
measurements, forces, monitors) are stacked column by column, so nothing has to be
re-evaluated after the run.  A leaf module: nothing here knows ARIS.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["run_chunked", "DEFAULT_CHUNK"]

#: Steps per ``mapaccum`` call: large enough that the Python round trips do not matter
#: (100 calls for 100 s at 1 kHz, against ~40 µs of work per sample), small enough to build
#: at once (measured on the sampled ARIS loop: 0.05 s for 1000 steps, 0.77 s for 10 000).
DEFAULT_CHUNK = 1000

_CACHE: dict = {}


def _mapaccum(step: ca.Function, n: int) -> ca.Function:
    """The ``mapaccum`` of ``n`` steps, built once per step function and length (the
    step is kept referenced beside it, so its id is not reused while cached)."""
    key = (id(step), n)
    if key not in _CACHE:
        if len(_CACHE) > 64:  # a few step functions and lengths per process
            _CACHE.clear()
        # accumulate the first input into the first output; the rest are per-sample
        _CACHE[key] = (step.mapaccum(f"{step.name()}_chunk{n}", n, [0], [0]), step)
    return _CACHE[key][0]


def run_chunked(step: ca.Function, z0, inputs, *, chunk: int = DEFAULT_CHUNK):
    """Iterate ``z_{k+1}, r_k = step(z_k, u_k)`` over the columns of ``inputs``.

    Parameters
    ----------
    step : casadi.Function
        ``(z, in_1, …, in_m) → (z_next, rec_1, …, rec_p)``: the state is the first input and
        the first output (same shape, a column); every other input is one column per sample.
    z0 : array_like (nz,)
        Initial state.
    inputs : sequence of array_like, each (n_i, M)
        Per-sample inputs, M samples (one column each).
    chunk : int
        Steps per ``mapaccum`` call.

    Returns
    -------
    Z : ndarray (nz, M)
        The states *after* each step (``z_1 … z_M``).
    records : list of ndarray, each (p_j, M)
        The step's further outputs at every sample (evaluated at ``z_k``, before the step).

    Examples
    --------
    >>> z, u = ca.SX.sym("z"), ca.SX.sym("u")
    >>> step = ca.Function("step", [z, u], [0.5 * z + u, 2 * z])
    >>> Z, (r,) = run_chunked(step, [1.0], [np.ones((1, 5))], chunk=2)
    >>> Z.ravel().tolist(), r.ravel().tolist()
    ([1.5, 1.75, 1.875, 1.9375, 1.96875], [2.0, 3.0, 3.5, 3.75, 3.875])
    """
    if chunk < 1:
        raise ValueError(f"chunk must be ≥ 1, got {chunk}")
    ins = [np.atleast_2d(np.asarray(a, float)) for a in inputs]
    if len(ins) != step.n_in() - 1:
        raise ValueError(f"{step.name()} takes {step.n_in() - 1} per-sample inputs, got "
                         f"{len(ins)}")
    M = ins[0].shape[1] if ins else 0
    if any(a.shape[1] != M for a in ins):
        raise ValueError("every per-sample input needs the same number of columns")
    z = np.asarray(z0, float).reshape(-1, 1)
    Zs, recs = [], [[] for _ in range(step.n_out() - 1)]
    for s in range(0, M, chunk):
        e = min(M, s + chunk)
        out = _mapaccum(step, e - s)(z, *[ca.DM(a[:, s:e]) for a in ins])
        out = out if isinstance(out, tuple | list) else (out,)
        Zc = np.array(out[0])
        Zs.append(Zc)
        for j, r in enumerate(out[1:]):
            recs[j].append(np.array(r))
        z = Zc[:, -1:]
    nz = z.shape[0]
    Z = np.hstack(Zs) if Zs else np.zeros((nz, 0))
    return Z, [np.hstack(r) if r else np.zeros((step.size1_out(j + 1), 0))
               for j, r in enumerate(recs)]
