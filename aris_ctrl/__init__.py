"""aris-ctrl: Kane's-method models and controller design for the Active Rack Isolation System.

The pipeline, stage by stage (each module imports only from those above it):

``params``      model files → validated physical data in ft, slug, lbf, s, rad
``kane``        a generic Kane's-method engine on CasADi symbolics
``plant``       the ARIS truth model and nonlinear model built with ``kane``
``simulate``    CasADi integrators with linkage-closure and full-extension monitoring
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("aris-ctrl")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"
