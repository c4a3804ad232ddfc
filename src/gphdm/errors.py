"""The project's exception type.

Every error caused by bad input (data files, arguments, model files) is a :class:`GPHDMError`,
a subclass of :class:`ValueError`, whose message names the culprit (argument, file, row or node).
The command line turns it into one line on stderr and exit status 2.
"""


class GPHDMError(ValueError):
    """Bad input to gphdm: the message says what is wrong and where."""


class ModelFileError(GPHDMError):
    """A model or checkpoint file that cannot be loaded (truncated, corrupt, foreign, future version)."""


class NumericalError(GPHDMError, ArithmeticError):
    """A computation that could not be made finite (e.g. Cholesky failing at the largest jitter)."""
