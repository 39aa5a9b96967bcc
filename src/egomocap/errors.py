"""User-facing errors.

Every problem a user can cause (a missing file, a corrupt video, a stage run out of order) raises
:class:`EgomocapError` with one line that names the file and the problem. The CLI prints that line
and exits with status 2; anything else is a bug and keeps its traceback.
"""


class EgomocapError(RuntimeError):
    """An error caused by input or by the run folder's state; its message is one line for the user."""


class InputError(EgomocapError):
    """A file or folder given by the user is missing, empty, corrupt or of the wrong format."""


class StageOrderError(EgomocapError):
    """A stage was asked to run before the stage whose outputs it needs."""


class NotBuiltError(EgomocapError):
    """A subcommand whose implementation has not landed yet."""
