"""Error types whose message is one line naming the cause and, where possible, the fix.

The CLI prints ``error: <message>`` and exits with status 2 for any of these.
"""


class ContactHandoverError(Exception):
    """Base class for every user-facing error of the package."""


class AssetError(ContactHandoverError):
    """An asset (mesh, URDF, checkpoint, data file) is missing or unreadable."""


class UnknownObjectError(ContactHandoverError):
    """An object name that the catalogue does not know."""


class InputError(ContactHandoverError):
    """Bad input data: wrong shape, NaN, empty, out of range."""


class CheckpointError(ContactHandoverError):
    """A model checkpoint is missing, corrupt or does not match the architecture."""


class ObserverStop(ContactHandoverError):
    """Raised by a caller's observer (e.g. of `sim.grasp_execution.execute_ranked_grasps`) to
    end a step on purpose: recorded as "stopped", not reported as an error."""
