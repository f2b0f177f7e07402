"""Exception types of torus-mesh.

Every error a user can cause (bad input, a cloud that is not a torus, a parameterization that
folds, an output that cannot be written) is raised as a subclass of :class:`TorusMeshError` with
a message that names the problem and gives a hint. The CLI and the plugins print ``str(error)``
as one line. :class:`InputError` and its subclass :class:`FileFormatError` are also
``ValueError`` subclasses, so ``except ValueError`` written against older versions still works.
:class:`Terminated` is not an error but how SIGTERM reaches the code (see ``docs/errors.md``).
"""


class TorusMeshError(Exception):
    """Base class of all errors raised by torus-mesh on purpose."""


class InputError(TorusMeshError, ValueError):
    """The input points or options are unusable (NaN, too few points, wrong shape, bad option)."""


class FileFormatError(InputError):
    """A file could not be read or does not hold what was expected."""


class OutputError(TorusMeshError):
    """An output file cannot be written: its folder is missing or read-only, the path is a folder,
    the disk is full, ... Raised before the work starts whenever the problem is visible then."""


class DisconnectedGraphError(TorusMeshError):
    """The neighbour graph falls apart into several pieces at the chosen k."""


class NotATorusError(TorusMeshError):
    """The cloud does not look like a sampled 2-torus (sphere, curve, several tori, ...)."""


class ParameterizationFoldError(TorusMeshError):
    """The (u, v) parameterization folds over or overlaps; no mesh is returned."""


class NonOrientableError(TorusMeshError):
    """A triangle mesh cannot be consistently oriented (e.g. a Moebius strip or Klein bottle)."""


class NonManifoldError(TorusMeshError):
    """A triangle mesh has an edge shared by more than two faces."""


class UnderSampledError(NotATorusError):
    """The cloud looks like a torus whose thinner loop has too few points around it to mesh."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C raises KeyboardInterrupt, so the same
    clean-up (temporary files removed, previous outputs untouched) runs for both."""
