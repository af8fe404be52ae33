"""The root of every error twin raises on purpose, with one base class per pipeline stage.

``TwinError`` is what a caller (or the CLI) catches to tell "the input or the physics said no"
from a bug: the CLI prints a ``TwinError`` as one line and exits 2, and anything else as an
internal error with its traceback (``twin/cli.py``). Each stage raises subclasses of its own
base, defined next to the code that raises them:

=================  ======================  =================================================
stage              base                    raised for
=================  ======================  =================================================
``twin.spec``      :class:`SpecError`      a spec field or CLI value outside its range
``twin.model``     :class:`ModelError`     non-physical activations, statics without an
                                           equilibrium
``twin.control``   :class:`ControlError`   an inverse problem that cannot be posed
``twin.sim``       :class:`SimError`       a twin that cannot be built, or went unstable
``twin.record``    :class:`RecordingError` unreadable or inconsistent recordings
``twin.loop``      :class:`LoopError`      runs that combine planning with the twin
``twin.batch``     :class:`BatchError`     a chunk's deliberate error that could not cross
                                           a process boundary as itself
``twin.commands``  :class:`UsageError`     command-line arguments
=================  ======================  =================================================

Where Python has a conventional type for the same mistake the subclass derives from it too
(``SpecError`` is a ``ValueError``), so ``except ValueError`` in user code keeps working.
"""

from __future__ import annotations


class TwinError(Exception):
    """Root of the errors twin raises on purpose; their messages are one line a user can act
    on."""


class SpecError(TwinError, ValueError):
    """A spec field has a value outside its allowed range.

    The message always names the field (as a dotted TOML path), the value that arrived and what
    was expected, so a user can fix the file without reading code.
    """

    def __init__(self, field: str, message: str, *, source: str | None = None):
        self.field = field
        self.source = source
        self.detail = message
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{field}: {message}")


class ModelError(TwinError):
    """The physics of the model has no answer for these inputs."""


class ControlError(TwinError, ValueError):
    """An inverse problem or path that cannot be set up as given."""


class SimError(TwinError):
    """Root of the MuJoCo twin's errors."""


class RecordingError(TwinError):
    """Root of all errors raised by ``twin.record``."""


class LoopError(TwinError):
    """A run that combines planning with the twin cannot go on."""


class BatchError(TwinError):
    """Root of the errors raised by ``twin.batch`` (a chunk's own errors keep their type)."""


class UsageError(TwinError, ValueError):
    """A command-line argument is not usable (the message names the option)."""


__all__ = ["BatchError", "ControlError", "LoopError", "ModelError", "RecordingError", "SimError",
           "SpecError", "TwinError", "UsageError"]
