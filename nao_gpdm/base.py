"""What every estimator of the project shares: scikit-learn's parameter protocol.

``get_params``/``set_params`` read the ``__init__`` signature, so
``sklearn.base.clone`` works on the reductions, the GPDM and the baselines
without the project depending on scikit-learn.
"""

from __future__ import annotations

import inspect
from typing import Any

from nao_gpdm.exceptions import ParameterError

__all__ = ["ParamsMixin"]


class ParamsMixin:
    """``get_params``/``set_params`` over the ``__init__`` parameters, stored as given."""

    @classmethod
    def _param_names(cls) -> list[str]:
        signature = inspect.signature(cls.__init__)
        return [
            name
            for name, p in signature.parameters.items()
            if name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
        ]

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The ``__init__`` parameters, as given (``deep`` only for scikit-learn's ``clone``)."""
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params: Any) -> ParamsMixin:
        """Set ``__init__`` parameters; returns self.

        Raises:
            ParameterError: a name that is not an ``__init__`` parameter.
        """
        valid = self._param_names()
        for key, value in params.items():
            if key not in valid:
                raise ParameterError(key, f"{type(self).__name__} has no parameter {key!r}")
            setattr(self, key, value)
        return self

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({params})"
