"""Error classes of visavoid; each says what went wrong and how to fix it.

A `VisavoidError` is a user error: a bad option, a missing or foreign input, an output that
would overwrite something. The command line prints it as one line (exit status 2); any other
exception is a bug and keeps its traceback. Each class also subclasses the builtin it
replaces, so `except ValueError` (or `FileExistsError`, `KeyError`) still catches it.
"""


class VisavoidError(Exception):
    """Base class of every error raised on purpose by visavoid."""


class UnknownNameError(VisavoidError, KeyError):
    """A registry was asked for a name it does not hold."""

    def __str__(self) -> str:  # KeyError would otherwise repr() the message
        return str(self.args[0]) if self.args else ""


class ConfigError(VisavoidError, ValueError):
    """An option, argument or config field has a value it does not accept (alone or together)."""


class InputNotFoundError(VisavoidError, FileNotFoundError):
    """A file or folder the user named as input (a model, a token file, a data set) is missing."""


class OutputExistsError(VisavoidError, FileExistsError):
    """An output path exists (or a file stands where a folder must go); nothing is overwritten."""


class UnknownOptionError(VisavoidError, TypeError):
    """A policy (or other factory) was given an option it does not take."""


class DatasetError(VisavoidError):
    """A dataset file or folder is missing, corrupt, foreign or of the wrong version."""


class EpisodeNotFoundError(DatasetError, IndexError):
    """A dataset has no usable episode of that number (numbers can have gaps)."""


class NotFittedError(VisavoidError, ValueError):
    """A model was used before `fit` was called."""


class RenderBackendError(VisavoidError, RuntimeError):
    """No OpenGL backend could render MuJoCo scenes; the message names the package to install."""


class CheckpointError(VisavoidError, ValueError):
    """A model checkpoint is missing, corrupt, foreign, of the wrong version or inconsistent."""


class ChecksumWarning(UserWarning):
    """Data without checksums (recorded by an older visavoid) is read: damage would go unseen."""


class ConvergenceWarning(UserWarning):
    """An iterative fit or inference (NNOA training, loopy belief propagation) stopped at
    its iteration limit before it converged."""
