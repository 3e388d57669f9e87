"""The scikit-learn estimator base of the models, with parameters checked early.

scikit-learn's rule is that `__init__` stores its arguments as given and that `fit`
validates them; this project also wants a bad parameter to fail where it is written. So a
`CheckedEstimator` stores its arguments unchanged, then calls `_validate_params()`, which
reads them and raises (`ConfigError`, the project's one template) without changing any;
`set_params` validates too and leaves the estimator as it was when a value is refused, and
`fit` validates again (for attributes assigned directly). `get_params`, `clone` and the
`repr` are scikit-learn's.
"""

from __future__ import annotations

import difflib

from sklearn.base import BaseEstimator

from visavoid.errors import ConfigError


class CheckedEstimator(BaseEstimator):
    """`BaseEstimator` whose `set_params` refuses unknown names and bad values with a
    `ConfigError`. Subclasses call `self._validate_params()` at the end of `__init__`."""

    def _validate_params(self) -> None:  # overrides scikit-learn's constraint-based check
        """Raise `ConfigError` for a bad parameter; change nothing."""

    def set_params(self, **params):
        """Set parameters (as scikit-learn's), then validate them all.

        Raises:
            ConfigError: an unknown parameter, or a bad value (the estimator keeps its
                previous parameters).
        """
        names = self._get_param_names()
        for name in params:
            if name not in names:
                close = difflib.get_close_matches(name, names, n=1)
                hint = f" Did you mean: {close[0]!r}?" if close else ""
                raise ConfigError(
                    f"{type(self).__name__} has no parameter {name!r}.{hint} Its parameters "
                    f"are {', '.join(names)}."
                )
        before = {name: getattr(self, name) for name in params}
        super().set_params(**params)
        try:
            self._validate_params()
        except ValueError:
            for name, value in before.items():
                setattr(self, name, value)
            raise
        return self
