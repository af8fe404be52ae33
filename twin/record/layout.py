"""Where twin's recordings go and how densely they sample (docs/formats.md): the defaults the
recorder, the library's :class:`twin.loop.RecordOptions` and the CLI's flags share."""

#: Directory of default recordings (relative to the working directory).
DEFAULT_DIRECTORY = "recordings"
#: Environment variable that overrides :data:`DEFAULT_DIRECTORY`.
RECORD_DIR_ENV = "TWIN_RECORD_DIR"
#: Full state and visualisation every this many steps (the inputs are logged every step).
DEFAULT_RECORD_EVERY = 25

__all__ = ["DEFAULT_DIRECTORY", "DEFAULT_RECORD_EVERY", "RECORD_DIR_ENV"]
