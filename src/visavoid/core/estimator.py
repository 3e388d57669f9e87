"""The scikit-learn estimator base of the models, with parameters checked early.

scikit-learn's rule is that `__init__` stores its arguments as given and that `fit`
validates them; this project also wants a bad parameter to fail where it is written. So a
`CheckedEstimator` stores its arguments unchanged, then calls `_validate_params()`, which
builds the estimator's typed config (`config_class`, made with `visavoid.core.config.config`)
from `get_params()`: each field declares its type and constraint, `__post_init__` what the
fields must satisfy together, and a bad value raises one `ConfigError` in the project's one
template ("The nnoa model's n_hidden must be ≥ 1. Got 0."), changing nothing. `set_params`
validates too and leaves the estimator as it was when a value is refused, and `fit`
validates again (for attributes assigned directly). `get_params`, `clone` and the `repr`
are scikit-learn's.

The configs check values strictly (`StrictInt`, `StrictBool`, ...: "8" is not a whole
number, 1 is not true), since the estimator goes on to use the values as given, not the
config's conversions of them.
"""

from __future__ import annotations

import difflib
from typing import ClassVar

from sklearn.base import BaseEstimator

from visavoid.errors import ConfigError


class CheckedEstimator(BaseEstimator):
    """`BaseEstimator` whose parameters are checked by its typed config (`config_class`)
    and whose `set_params` refuses unknown names and bad values with a `ConfigError`.
    Subclasses set `config_class` and call `self._validate_params()` at the end of
    `__init__`."""

    #: the config class whose fields are the estimator's parameters (None: no checks)
    config_class: ClassVar[type | None] = None

    @property
    def config(self):
        """The parameters as the estimator's typed config (`config_class`), checked.

        Raises:
            ConfigError: a bad parameter, alone or with the others.
        """
        if self.config_class is None:
            raise TypeError(f"{type(self).__name__} declares no config_class.")
        return self.config_class(**self.get_params(deep=False))

    def _validate_params(self) -> None:  # overrides scikit-learn's constraint-based check
        """Raise `ConfigError` for a bad parameter (by building `config`); change nothing."""
        if self.config_class is not None:
            self.config  # noqa: B018 (built for its checks)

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
