"""Recording readers and writer (DESIGN.md, "Recording folder").

Read any supported layout lazily, frame by frame, with :func:`open_recording`; write the native
folder with :class:`RecordingWriter` / :func:`write_recording` (or ``.npz`` with
:func:`write_npz`). Depth is delivered in millimetres (float32, 0 = no data), colour as uint8 RGB.
"""

from jaxhand.io.base import (
    Frame,
    GapWarning,
    MissingIntrinsicsWarning,
    Recording,
    RecordingError,
    RecordingWarning,
    UnreadableFrameWarning,
)
from jaxhand.io.readers import (
    FORMATS,
    NYU_KINECT,
    SR305,
    TUM_FR1,
    detect_format,
    open_recording,
)
from jaxhand.io.writer import RecordingWriter, depth_to_counts, write_npz, write_recording

__all__ = [
    "FORMATS",
    "NYU_KINECT",
    "SR305",
    "TUM_FR1",
    "Frame",
    "GapWarning",
    "MissingIntrinsicsWarning",
    "Recording",
    "RecordingError",
    "RecordingWarning",
    "RecordingWriter",
    "UnreadableFrameWarning",
    "depth_to_counts",
    "detect_format",
    "open_recording",
    "write_npz",
    "write_recording",
]
