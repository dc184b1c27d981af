"""Recording readers and writer (docs/design.md, "Recording folder").

Read any supported layout lazily, frame by frame, with :func:`open_recording`; write the native
folder with :class:`RecordingWriter` / :func:`write_recording` (or ``.npz`` with
:func:`write_npz`). Depth is delivered in millimetres (float32, 0 = no data), colour as uint8 RGB.

Where things are:

- ``open``: :func:`open_recording`, :func:`detect_format`, :data:`FORMATS`
- one reader per layout: ``folder`` (native and flat folders), ``tum``, ``nyu``, ``npz``,
  ``perframe`` (one sub-folder per frame); ``bag`` and ``mkv`` (optional extras, imported when
  such a file is opened)
- ``recording``: :class:`Recording`, the base of every reader (frame access, metadata, summary);
  ``reader``: its subclass that resolves intrinsics and timestamps, for image-file layouts
- ``frame``: :class:`Frame`; ``errors``: the exception and warnings
- ``decode`` (PNG -> depth counts, colour), ``intrinsics`` (and :class:`CameraSpec`, the camera
  as a user says it), ``numbering`` (gaps, timestamps.csv), ``keypoints`` (init.json, ground
  truth, which hand), ``plausible`` (is the depth that of a hand at a table?): helpers
- ``writer``: :class:`RecordingWriter`, :func:`write_recording`, :func:`write_npz`
"""

from jaxhand.io.errors import (
    GapWarning,
    MissingIntrinsicsWarning,
    RecordingError,
    RecordingWarning,
    UnreadableFrameWarning,
)
from jaxhand.io.folder import SR305
from jaxhand.io.frame import Frame
from jaxhand.io.intrinsics import CameraSpec
from jaxhand.io.nyu import NYU_KINECT
from jaxhand.io.open import FORMATS, detect_format, open_recording
from jaxhand.io.recording import Recording
from jaxhand.io.tum import TUM_FR1
from jaxhand.io.writer import RecordingWriter, depth_to_counts, write_npz, write_recording

__all__ = [
    "FORMATS",
    "CameraSpec",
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
