"""The errors the core raises, in one place (as ``sklearn.exceptions``).

Three families, each a standard exception so callers that only know the standard
library still catch them:

* :class:`NotFittedError` - an estimator used before ``fit``;
* :class:`ParameterError` - a bad parameter; ``field`` names it (the command line
  maps it to the flag to change);
* :class:`DataError` - input data that cannot be used (recordings, motion files,
  model files, a model that does not fit the robot); subclasses say why.

Specific errors subclass these beside the code that raises them (joints in
:mod:`nao_gpdm.joints`, training inputs in :mod:`nao_gpdm.datasets`); the bag
package's errors are in :mod:`nao_gpdm.bag.errors`.
"""

from __future__ import annotations

__all__ = [
    "DataError",
    "ModelFileError",
    "ModelMismatchError",
    "NotFittedError",
    "ParameterError",
]


class NotFittedError(ValueError, AttributeError):
    """An estimator (reduction, GPDM, baseline) was used before ``fit``.

    ``ValueError`` and ``AttributeError`` both, as scikit-learn's, so code written
    against either (or against ``hasattr``) keeps working.
    """


class ParameterError(ValueError):
    """A parameter with a bad value; ``field`` names it, ``reason`` says what is wrong."""

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")

    def __reduce__(self):
        # pickled across process pools (the demo, the study) by its two arguments
        return (type(self), (self.field, self.reason))


class DataError(ValueError):
    """Input data that cannot be used; the message says what to fix."""


class ModelFileError(DataError):
    """A model file that cannot be loaded: not one, another format version, truncated, tampered."""


class ModelMismatchError(DataError):
    """A model that cannot drive this robot or stream (joints, rate, dimension)."""
