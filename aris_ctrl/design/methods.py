"""The synthesis methods a design file may name: their names, options and defaults, once.

:data:`REGISTRY` is the one list: :mod:`aris_ctrl.design.spec` checks a design file's
``method``, ``compare`` and ``[synthesis]`` keys against it, :func:`method_options` picks
one method's options out of the ``[synthesis]`` table, and
:func:`aris_ctrl.design.synthesis.synthesize` dispatches on its names (each is the name of
the function in :mod:`aris_ctrl.design.synthesis`; the defaults are those functions'
keyword defaults, which a test checks).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import DesignFileError

__all__ = ["Option", "Method", "REGISTRY", "METHOD_NAMES", "DESIGN_OPTIONS",
           "SYNTHESIS_KEYS", "output_feedback_methods", "method_options", "shaping_options",
           "REDUCTION_OPTIONS"]


@dataclass(frozen=True)
class Option:
    """One ``[synthesis]`` key.

    Attributes
    ----------
    name : str
    kind : {"number", "boolean", "frequencies", "table"}
        ``"frequencies"``: a list of positive frequencies, Hz (a tuple, possibly empty);
        ``"table"``: a sub-table (``[synthesis.NAME]``), checked by its method's parser.
    default : float or bool or tuple or None
    minimum : float, optional
        Smallest allowed value (numbers).
    positive : bool
        Numbers must be > 0.
    doc : str
    """

    name: str
    kind: str
    default: float | bool | tuple | None
    minimum: float | None = None
    positive: bool = False
    doc: str = ""


@dataclass(frozen=True)
class Method:
    """A synthesis method: its name (the function in :mod:`aris_ctrl.design.synthesis`),
    whether it gives an output-feedback controller (a gain file needs one), its options."""

    name: str
    output_feedback: bool
    options: tuple[Option, ...] = ()
    doc: str = ""


_TIME_LIMIT = Option("time_limit", "number", 600.0, positive=True,
                     doc="solver time limit, s (LMI methods)")

#: The classical loop's options (:func:`aris_ctrl.design.synthesis.classical`); also the
#: shaping of the H∞ loop-shaping design (``hinf`` with ``loop_shaping = true``).
_CLASSICAL = (
    Option("acceleration_gain", "number", 2.0, minimum=0.0,
           doc="g, translations: apparent mass (1 + g)·m below the roll-off"),
    Option("acceleration_gain_rotation", "number", 2.0, minimum=0.0,
           doc="g, rotations"),
    Option("acceleration_rolloff_hz", "number", 10.0, positive=True,
           doc="first-order roll-off of the acceleration feedback, Hz"),
    Option("acceleration_poles_hz", "frequencies", (),
           doc="translations: the acceleration filter's roll-off poles, Hz, instead of the "
               "first-order roll-off (e.g. two for a second-order roll-off)"),
    Option("acceleration_zeros_hz", "frequencies", (),
           doc="translations: the acceleration filter's lead zeros, Hz (no more than poles)"),
    Option("acceleration_poles_hz_rotation", "frequencies", (), doc="the same, rotations"),
    Option("acceleration_zeros_hz_rotation", "frequencies", (), doc="the same, rotations"),
    Option("velocity_gain", "number", 0.3, minimum=0.0,
           doc="c, translations, 1/s: blended (absolute above blend_hz) velocity"),
    Option("velocity_gain_rotation", "number", 0.3, minimum=0.0, doc="c, rotations, 1/s"),
    Option("position_gain", "number", 0.0, minimum=0.0,
           doc="k, translations, 1/s²: relative position (adds stiffness)"),
    Option("position_gain_rotation", "number", 0.0, minimum=0.0,
           doc="k, rotations, 1/s²"),
    Option("blend_hz", "number", 0.005, positive=True,
           doc="complementary filters' crossover (accelerometers above, gaps below), Hz"),
)

#: The methods, in the order the documentation lists them.
REGISTRY: dict[str, Method] = {m.name: m for m in (
    Method("lqr", False, doc="LQR state feedback on the design plant's weights"),
    Method("lqg", True, (
        Option("ltr_q", "number", 0.0, minimum=0.0,
               doc="loop transfer recovery at the controls: fictitious process noise "
                   "q²·B2·B2ᵀ in the Kalman filter (0: none; aris_ctrl.design.ltr)"),),
        doc="LQR + Kalman filter (separation principle)"),
    Method("h2", True, doc="H2 output feedback (Riccati)"),
    Method("hinf", True, (
        Option("suboptimality", "number", 1.0, minimum=1.0,
               doc="the central controller at this multiple of the optimal γ (≥ 1; loop "
                   "shaping: > 1, 1.1 is usual)"),
        Option("loop_shaping", "boolean", False,
               doc="McFarlane–Glover H∞ loop shaping around the classical loop (the "
                   "classical options below are the shaping) instead of the weighted "
                   "generalized plant (aris_ctrl.design.loopshaping)"),
        *_CLASSICAL),
        doc="H∞ output feedback, Riccati γ-iteration (slycot sb10ad), or H∞ loop shaping"),
    Method("hinf_lmi", True, (
        Option("strictly_proper", "boolean", False, doc="force D_K = 0"),
        Option("coupling_margin", "number", 1e-2, positive=True,
               doc="[[X, I], [I, Y]] ⪰ margin·I"),
        Option("decoupled", "boolean", False,
               doc="γ₀ from sb10ad's bisection bound; the projection LMIs at (1 + δ)γ₀ in "
                   "two steps (filter, then control side): large plants"),
        _TIME_LIMIT), doc="H∞ output feedback by LMIs (cvxpy + Clarabel)"),
    Method("hinf_lmi_state", False, (_TIME_LIMIT,),
           doc="H∞ state feedback by the bounded-real lemma"),
    # ---- LMI-only designs (issue 14, item 3; branch lmi) ------------------------------
    Method("hinf_lmi_region", True, (
        Option("pole_region", "table", None,
               doc="[synthesis.pole_region]: sigma (1/s), zeta, omega_max (rad/s) — "
                   "closed-loop poles with Re λ ≤ −sigma, damping ≥ zeta, |λ| ≤ omega_max"),
        _TIME_LIMIT),
        doc="H∞ output feedback with regional pole placement (Chilali–Gahinet LMI regions, "
            "common Lyapunov matrix; aris_ctrl.design.lmi_regions)"),
    Method("h2_hinf_lmi_state", False, (
        Option("hinf_bound", "number", 0.0, minimum=0.0,
               doc="bound on ‖T_zw‖∞ of the whole w → z (0: none, the H2-optimal gain)"),
        Option("h2_channel", "table", None,
               doc="[synthesis.h2_channel]: inputs, outputs — lists of w and z signal "
                   "names of the H2 channel (default: the stator accelerations → every z "
                   "without feedthrough from them)"),
        _TIME_LIMIT),
        doc="mixed H2/H∞ state feedback (Khargonekar–Rotea LMIs, one Lyapunov matrix; "
            "aris_ctrl.design.lmi_regions)"),
    # ---- end LMI-only designs ----------------------------------------------------------
    Method("classical", True, _CLASSICAL,
           doc="classical: acceleration feedback + blended velocity + relative position "
               "(aris_ctrl.design.classical)"),
)}

#: The method names.
METHOD_NAMES = tuple(REGISTRY)

#: ``[synthesis]`` keys that belong to the design plant, not to a method.
DESIGN_OPTIONS = (
    Option("delay_samples", "number", 1.0, minimum=0.0,
           doc="the digital loop's delay in sample periods (a Padé model in the plant)"),
)

# --------------------------------------------------------------------------- reduction
# (issue 14, item 4; branch lmi) — keys of every output-feedback method, applied by
# aris_ctrl.design.synthesis.synthesize after the method: keyword defaults of synthesize().
#: ``[synthesis]`` keys of controller order reduction (:mod:`aris_ctrl.design.reduction`).
REDUCTION_OPTIONS = (
    Option("controller_order", "number", 0.0, minimum=0.0,
           doc="states of the reduced controller (closed-loop weighted balanced "
               "truncation, the closed loop recomputed); 0: full order"),
    Option("reduce_auto", "boolean", False,
           doc="reduce to the smallest order that keeps the achieved H∞ norm within "
               "reduction_tolerance and the continuous loop's disk margins within it"),
    Option("reduction_tolerance", "number", 0.02, positive=True,
           doc="reduce_auto: allowed relative rise of the norm and fall of the margins"),
)
# --------------------------------------------------------------------------- end reduction

#: Every key a ``[synthesis]`` table may hold: name → :class:`Option`.
SYNTHESIS_KEYS: dict[str, Option] = {
    **{o.name: o for m in REGISTRY.values() for o in m.options},
    **{o.name: o for o in DESIGN_OPTIONS},
    **{o.name: o for o in REDUCTION_OPTIONS},
}


def output_feedback_methods() -> tuple:
    """Names of the methods that give an output-feedback controller."""
    return tuple(n for n, m in REGISTRY.items() if m.output_feedback)


def method_options(method: str, synthesis: dict, path=None) -> dict:
    """The options of ``method`` found in a ``[synthesis]`` table.

    Keys of other methods (a design file's ``compare`` methods share the table) and of the
    design plant (:data:`DESIGN_OPTIONS`) are left out; the reduction keys
    (:data:`REDUCTION_OPTIONS`) present are kept for every method (``synthesize`` takes
    them); any other key is an error.

    Parameters
    ----------
    method : str
        A name of :data:`REGISTRY`.
    synthesis : dict
        The ``[synthesis]`` table (``DesignSpec.synthesis``).
    path : path-like, optional
        The design file, for the error message.

    Raises
    ------
    DesignFileError
        For an unknown method or a key that no method and not the design plant takes.
    """
    if method not in REGISTRY:
        raise DesignFileError(path or "<design>", "design", "method",
                              f"one of {', '.join(METHOD_NAMES)}, got {method!r}")
    for key in synthesis:
        if key not in SYNTHESIS_KEYS:
            raise DesignFileError(path or "<design>", "synthesis", key,
                                  f"a known option ({', '.join(sorted(SYNTHESIS_KEYS))})")
    own = {o.name for o in REGISTRY[method].options} | {o.name for o in REDUCTION_OPTIONS}
    return {k: v for k, v in synthesis.items() if k in own}


def shaping_options(options: dict) -> dict:
    """The classical loop's options among ``options`` (e.g. ``hinf``'s with ``loop_shaping``:
    its shaping), as :func:`aris_ctrl.design.synthesis.classical` takes them."""
    own = {o.name for o in _CLASSICAL}
    return {k: v for k, v in options.items() if k in own}
