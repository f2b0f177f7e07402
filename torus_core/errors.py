"""Exception types of torus-mesh.

Every error a user can cause (bad input, a cloud that is not a torus, a parameterization that
folds) is raised as a subclass of :class:`TorusMeshError` with a message that names the problem
and gives a hint. The CLI and the plugins print ``str(error)`` as one line.
"""


class TorusMeshError(Exception):
    """Base class of all errors raised by torus-mesh on purpose."""


class InputError(TorusMeshError, ValueError):
    """The input points or options are unusable (NaN, too few points, wrong shape, bad option)."""


class FileFormatError(InputError):
    """A file could not be read or does not hold what was expected."""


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
