"""The toolbox's own exception and warning types.

Every error a user can cause names *where* it happened: the file, table and key of a
model or design file, the actuator and time of a singular configuration, or the solver
status of a failed synthesis.
"""


class ArisError(Exception):
    """Base class of every error raised by aris-ctrl."""


class FileContentError(ArisError, ValueError):
    """A model or design file is malformed: names the file, the table, the key and what
    was expected (``FILE: [TABLE] key 'KEY': EXPECTED``).

    Attributes
    ----------
    path : str
    table : str or None
        The table (``actuator.2``, ``weights.effort``); None at the top level.
    key : str
    expected : str
    """

    def __init__(self, path, table, key, expected):
        self.path, self.table, self.key, self.expected = str(path), table, key, expected
        where = f"[{table}]" if table else "top level"
        super().__init__(f"{self.path}: {where} key '{key}': {expected}")


class ModelFileError(FileContentError):
    """A model file is malformed: names the file, the table, the key and what was expected."""


class ModelFileWarning(UserWarning):
    """A model-file value was accepted after a correction (e.g. a DCM re-orthonormalized)."""


class FullExtensionError(ArisError):
    """A linkage reached (or came within the margin of) its singular, fully extended pose."""


class SingularConfigurationError(ArisError):
    """A configuration at which a linkage Jacobian is singular was requested."""


class DesignFileError(FileContentError):
    """A design file is malformed: names the file, the table, the key and what was expected."""


class SynthesisError(ArisError):
    """A controller synthesis failed; carries the best gamma found and the solver status.

    Attributes
    ----------
    gamma : float or None
        The best (smallest) gamma found before the failure, if any.
    status : str or None
        The solver's status (e.g. Clarabel's ``"infeasible"``, slycot's info code).
    method : str or None
        The synthesis method that failed.
    """

    def __init__(self, message, *, gamma=None, status=None, method=None):
        self.gamma, self.status, self.method = gamma, status, method
        super().__init__(message)
