"""MCAP recordings: Foxglove-readable channels, metadata, attachments; robust reading."""

from twin._lazy import exports

#: Exported names and their modules, imported on first use (twin._lazy): the commands read
#: twin.record.layout's constants at parse time without importing mcap.
_EXPORTS = {
    **dict.fromkeys(["CorruptRecording", "EmptyRecording", "NotAnMcapFile", "RecordingError",
                     "RecordingWarning", "TruncatedRecording"], "twin.record.errors"),
    **dict.fromkeys(["Recording", "open_recording"], "twin.record.reader"),
    "Recorder": "twin.record.writer",
}
__getattr__, __dir__ = exports(__name__, _EXPORTS, globals())

__all__ = sorted(_EXPORTS)
