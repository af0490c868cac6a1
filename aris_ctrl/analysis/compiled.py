"""The plant's Functions compiled to C, for the simulator and the closed-loop validation.

:func:`guarded_rhs` fuses the plant's right-hand side and its full-extension guard into one
function and compiles it; :func:`compiled_plant` is a drop-in copy of a plant with ``rhs``,
``inverse`` and ``outputs`` compiled.  Both build on :mod:`aris_ctrl.numerics.codegen`
(compiled once per machine, cached; ``ARIS_CTRL_COMPILE=0`` keeps them interpreted).

By default :func:`compiled_plant` compiles two libraries at once (:func:`plant_library`):
``rhs``, the guarded rhs and ``outputs`` are MX wrappers calling one SX core, so the
right-hand side's C is generated and compiled once instead of once per Function, and the
kinematic functions go to a second library compiled by a second ``gcc`` at the same time
(``benchmarks/bench_simulation.py`` measures it against the separate libraries).
``layout="separate"`` keeps the earlier layout.
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca

from ..mechanics.plant import OUTPUT_NAMES, PARAMETER_INPUTS, ArisPlant
from ..numerics.codegen import (
    cflags,
    compile_enabled,
    compile_function,
    compile_libraries,
    compiler,
    library_path,
)

__all__ = ["guarded_rhs", "compiled_plant", "plant_library", "library_parts", "sim_outputs",
           "LAYOUTS", "SIM_OUTPUTS"]

#: How :func:`compiled_plant` compiles: ``"library"`` (the default) the libraries of
#: :func:`plant_library`, in which the right-hand side's C appears once, compiled at once;
#: ``"separate"`` one library per Function, each with its own copy (the earlier layout, kept
#: for comparison).
LAYOUTS = ("library", "separate")

#: The outputs that depend on the state alone (:func:`plant_library`'s kinematics part).
_KINEMATIC_OUTPUTS = ("q", "reach", "transmission", "length", "closure", "position_S", "gap")


def _plant_cache(plant: ArisPlant) -> dict:
    return plant.info.setdefault("_codegen", {})


def guarded_rhs(plant: ArisPlant, cache_dir=None, *, compile: bool = True,
                flags=None) -> ca.Function:
    """The simulator's ODE right-hand side as one (compiled) function.

    ``(x[12], w[n+12], p[12n+11+2u], tau_floor) → ẋ[12]``: the plant's ``rhs`` with ``p``
    packed as ``[k (6n), c (6n), r_d (3), d_frame, phys (7 + 2u)]``
    (:meth:`~aris_ctrl.mechanics.plant.ArisPlant.parameters`),
    frozen (ẋ = 0) when some linkage's transmission |cos Q2 cos Q3| is at or below
    ``tau_floor`` — the guard that keeps an integrator from stepping through a singular
    pose.  The right-hand side and the guard share one inverse-kinematics pass.

    Built once per plant (kept in ``plant.info``); compiled with
    :func:`~aris_ctrl.numerics.codegen.compile_function` unless ``compile`` is false, falling
    back to the interpreted function (with a
    :class:`~aris_ctrl.numerics.codegen.CompileWarning`).
    """
    cache = _plant_cache(plant)
    if "guarded_rhs_sx" not in cache:
        n = plant.n_act
        x = ca.SX.sym("x", 12)
        w = ca.SX.sym("w", n + 12)
        p = ca.SX.sym("p", plant.n_parameters)
        floor = ca.SX.sym("tau_floor")
        xdot = plant.rhs(x, w, *plant.split_parameters(p))
        tau = ca.mmin(ca.fabs(plant.inverse(x)[2]))
        out = ca.if_else(tau > floor, xdot, ca.SX.zeros(12))
        cache["guarded_rhs_sx"] = ca.Function(
            f"aris_sim_rhs_{n}", [x, w, p, floor], [out], ["x", "w", "p", "tau_floor"],
            ["xdot"], {"cse": True})
    f = cache["guarded_rhs_sx"]
    if not compile:
        return f
    key = ("guarded_rhs", str(cache_dir), cflags(flags))
    if key not in cache:
        fc = compile_function(f, cache_dir, jacobian=False, flags=flags)
        if fc is f and compiler() is None:
            return f  # no compiler (yet): ask again next time, it costs nothing
        cache[key] = fc  # compiled, or a build that failed: not retried for this plant
    return cache[key]


def library_parts(plant: ArisPlant) -> tuple:
    """The two SX functions :func:`plant_library`'s wrappers call: ``aris_core_<n>`` and
    ``aris_kinematics_<n>`` (built once per plant, kept in ``plant.info``)."""
    cache = _plant_cache(plant)
    if "library_parts" not in cache:
        n = plant.n_act
        x, w = ca.SX.sym("x", 12), ca.SX.sym("w", n + 12)
        p, floor = ca.SX.sym("p", plant.n_parameters), ca.SX.sym("tau_floor")
        par = plant.split_parameters(p)
        o = dict(zip(OUTPUT_NAMES, plant.outputs(x, w, *par), strict=True))
        tau = ca.mmin(ca.fabs(plant.inverse(x)[2]))
        xdot = ca.if_else(tau > floor, plant.rhs(x, w, *par), ca.SX.zeros(12))
        core = ca.Function(f"aris_core_{n}", [x, w, p, floor],
                           [xdot, o["energy"], o["kinetic"], o["accel"]], {"cse": True})
        kinematics = ca.Function(f"aris_kinematics_{n}", [x],
                                 [o[k] for k in _KINEMATIC_OUTPUTS], {"cse": True})
        cache["library_parts"] = (core, kinematics)
    return cache["library_parts"]


#: The outputs the simulator keeps (:func:`sim_outputs`), in order.
SIM_OUTPUTS = ("q", "transmission", "length", "closure", "energy", "kinetic", "position_S")


def sim_outputs(plant: ArisPlant) -> ca.Function:
    """``aris_sim_outputs_<n>``: ``(x, w, p) → SIM_OUTPUTS`` (SX, ``p`` packed as for
    :func:`guarded_rhs`): the outputs the simulator records, without the accelerations —
    about half the instructions of ``outputs`` (the energy needs the mass matrix, not the
    solve); the same expressions (built once per plant, kept in ``plant.info``)."""
    cache = _plant_cache(plant)
    if "sim_outputs" not in cache:
        n = plant.n_act
        x, w = ca.SX.sym("x", 12), ca.SX.sym("w", n + 12)
        p = ca.SX.sym("p", plant.n_parameters)
        o = dict(zip(OUTPUT_NAMES, plant.outputs(x, w, *plant.split_parameters(p)),
                     strict=True))
        cache["sim_outputs"] = ca.Function(f"aris_sim_outputs_{n}", [x, w, p],
                                           [o[k] for k in SIM_OUTPUTS], ["x", "w", "p"],
                                           list(SIM_OUTPUTS), {"cse": True})
    return cache["sim_outputs"]


def plant_library(plant: ArisPlant) -> dict:
    """The plant's libraries, name → Functions: ``aris_plant_<n>`` (MX wrappers around two
    SX parts) and ``aris_plant_kin_<n>`` (the kinematic functions), independent of each
    other so that :func:`~aris_ctrl.numerics.codegen.compile_libraries` compiles them at
    once.

    * ``aris_core_<n>`` (SX, internal): ``(x, w, p, tau_floor) → (ẋ guarded, energy,
      kinetic, accel)`` — the right-hand side with the guard of :func:`guarded_rhs` and the
      outputs that need the dynamics (the kinetic energy ½ νᵀ M ν reuses its mass matrix);
    * ``aris_kinematics_<n>`` (SX, internal): the outputs of the state alone (inverse and
      forward kinematics, gaps);
    * ``aris_rhs``, ``aris_sim_rhs_<n>`` (the guarded one) and ``aris_outputs``: the plant's
      signatures, calling those two — CasADi generates a called function once per library,
      so the right-hand side's C appears once instead of in three libraries;
    * in the second library, ``aris_inverse`` (SX): the plant's own, and
      ``aris_sim_outputs_<n>`` (SX): :func:`sim_outputs`, what the simulator records.

    The right-hand side is the plant's expression graph evaluated as it is (common
    subexpressions merged): results equal the plant's Functions' to round-off (bitwise for
    ``rhs`` on this machine).
    """
    n = plant.n_act
    core, kinematics = library_parts(plant)
    xm, wm = ca.MX.sym("x", 12), ca.MX.sym("w", n + 12)
    pm, fm = ca.MX.sym("p", plant.n_parameters), ca.MX.sym("tau_floor")
    args = [ca.MX.sym(nm, plant.rhs.sparsity_in(2 + i))
            for i, nm in enumerate(PARAMETER_INPUTS)]
    packed = ca.vertcat(*args)
    xdot_m, energy, kinetic, accel = core(xm, wm, packed, -1.0)  # floor −1: never frozen
    rhs = ca.Function("aris_rhs", [xm, wm, *args], [xdot_m], ["x", "w", *PARAMETER_INPUTS],
                      ["xdot"])
    guarded = ca.Function(f"aris_sim_rhs_{n}", [xm, wm, pm, fm], [core(xm, wm, pm, fm)[0]],
                          ["x", "w", "p", "tau_floor"], ["xdot"])
    d = dict(zip(_KINEMATIC_OUTPUTS, kinematics(xm), strict=True))
    d.update(energy=energy, kinetic=kinetic, accel=accel, udot=xdot_m[6:12])
    outputs = ca.Function("aris_outputs", [xm, wm, *args], [d[k] for k in OUTPUT_NAMES],
                          ["x", "w", *PARAMETER_INPUTS], list(OUTPUT_NAMES))
    return {f"aris_plant_{n}": [rhs, guarded, outputs],
            f"aris_plant_kin_{n}": [plant.inverse, sim_outputs(plant)]}


def compiled_plant(plant: ArisPlant, cache_dir=None, *, flags=None,
                   functions=("rhs", "inverse", "outputs"), layout: str = "library"):
    """A copy of ``plant`` whose ``rhs``, ``inverse`` and ``outputs`` are compiled: a drop-in
    for :func:`aris_ctrl.analysis.simulate.simulate`, the closed-loop validation and anything else
    that calls them (inside CasADi graphs or from Python).

    The copy is made once per plant (kept in ``plant.info``; calling this again returns the
    same copy, so integrators cached in *its* ``info`` are reused) and has its own ``info``
    (integrators built for the interpreted plant are not shared); a plant of
    :meth:`~aris_ctrl.mechanics.plant.ArisPlant.with_physical` gets its parent's copy with its
    own default physical parameters (the same Functions and ``info``).  Without a C compiler the
    plant itself is returned (with a :class:`~aris_ctrl.numerics.codegen.CompileWarning`).

    ``layout`` (:data:`LAYOUTS`): ``"library"`` compiles the three (and the simulator's
    guarded right-hand side and :func:`sim_outputs`, kept in the copy's
    ``info["_guarded_rhs"]`` and ``info["_sim_outputs"]``) into the two libraries of
    :func:`plant_library`; ``"separate"`` compiles each of ``functions`` into its own
    library, one after the other, as before.

    Derivatives of the compiled functions are finite differences (``jacobian=False``): fine
    for CVODES' Adams/functional iteration (which evaluates none) and for a Newton
    iteration's Jacobian, not for an exact linearization (use
    :func:`aris_ctrl.analysis.linearize.linearize` on the interpreted plant, or
    :func:`~aris_ctrl.analysis.linearize.compiled_linearization`).
    """
    if plant.info.get("compiled"):
        return plant
    if not compile_enabled():
        return plant  # compiled code switched off on purpose: no warning
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    cache = _plant_cache(plant)
    key = ("compiled_plant", str(cache_dir), cflags(flags), tuple(functions), layout)
    if key in cache:
        return _with_physical_of(cache[key], plant)
    new, extra, libraries = {}, {}, {}
    if layout == "library" and set(functions) == {"rhs", "inverse", "outputs"}:
        lib = compile_libraries(plant_library(plant), cache_dir, flags=flags)
        if lib is None:
            return plant  # no compiler, or the build failed (warned): the interpreted plant
        new = {"rhs": lib["aris_rhs"], "inverse": lib["aris_inverse"],
               "outputs": lib["aris_outputs"]}
        libraries = {k: lib.paths[f"aris_{k}"] for k in new}
        extra["_guarded_rhs"] = lib[f"aris_sim_rhs_{plant.n_act}"]
        extra["_sim_outputs"] = lib[f"aris_sim_outputs_{plant.n_act}"]
        functions = ()
    for name in functions:
        f = getattr(plant, name)
        fc = compile_function(f, cache_dir, jacobian=False, flags=flags)
        if fc is f:
            if compiler() is None:
                return plant  # no compiler: the interpreted plant, asked again next time
            continue  # this one failed to build (warned): keep it interpreted
        new[name] = fc
        libraries[name] = library_path(f, cache_dir, jacobian=False, flags=flags)
    info = {k: v for k, v in plant.info.items() if not k.startswith("_")}
    info["compiled"] = tuple(new)
    info["_libraries"] = {k: str(v) for k, v in libraries.items()}  # name → its library
    info.update(extra)
    copy = replace(plant, **new, info=info, physical=None)
    cache[key] = copy
    return _with_physical_of(copy, plant)


def _with_physical_of(copy: ArisPlant, plant: ArisPlant) -> ArisPlant:
    """The compiled ``copy`` with the default physical parameters of ``plant`` (a plant of
    :meth:`~aris_ctrl.mechanics.plant.ArisPlant.with_physical` shares its parent's Functions
    and compiled code)."""
    if plant.physical is None:
        return copy
    return replace(copy, physical=plant.physical)
