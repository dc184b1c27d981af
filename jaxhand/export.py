"""Export a tracking result folder (``jaxhand.results``) to the formats other tools read.

Each exporter reads the folder's CSV files and ``run.json`` and writes, by default, under
``OUT/export/`` (``<name>`` is the folder's name)::

    <name>.nwb       NWB 2 file: pose (ndx-pose), joint angles, arm, quality flags, hand shape
                     (:func:`to_nwb`; needs pynwb and ndx-pose: ``pip install 'jaxhand[nwb]'``)
    <name>_dlc.csv   DeepLabCut-style 2D pose: keypoints projected to image pixels, likelihood
    <name>_dlc.h5    the same table as DeepLabCut's HDF5 (key ``df_with_missing``), written when
                     pandas and PyTables are installed (``pip install 'jaxhand[dlc]'``)
                     (:func:`to_dlc`)
    <name>.csv       one wide table for spreadsheets: keypoints, confidences, angles, arm, flags
                     (:func:`to_csv`)

Rows are the folder's tracked frames, in order: a folder still being written is read up to the
last frame that every file has. Frames flagged lost or without data keep the tracker's values
(not NaN); the flags come along (NWB ``tracking_quality``, the wide CSV's
``lost``, ``low_quality``, ``no_data``) and a lost frame's confidences are 0.

NWB layout (positions stored in mm, declared in metres: ``unit="meters"``,
``conversion=0.001``, so ``data * conversion`` is in SI units and ``data`` equals the folder's)::

    general/devices/camera              ndx-pose CalibratedCamera: intrinsic matrix (pixels),
                                        the intrinsics in its description
    general/subject                     Subject: species, subject id, the tracked hand
    processing/behavior/
        Skeletons/<hand>_hand           Skeleton: the 21 keypoints, the 20 bones (jaxhand.hand)
        PoseEstimation                  21 PoseEstimationSeries (T, 3), camera frame, mm, with
                                        timestamps (s, the recording's) and confidence
        joint_angles                    BehavioralTimeSeries: the 45 joint angles and
                                        elbow_flexion, one TimeSeries each, radians
        arm                             Position: SpatialSeries shoulder, elbow, wrist (T, 3), mm
        tracking_quality                BehavioralTimeSeries: the numeric quality.csv columns
                                        (flags lost, no_data, low_quality as 0/1, ...)
        hand_shape                      DynamicTable: the hand model's sizes per part, mm
"""

from __future__ import annotations

import csv
import json
import math
import uuid
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from jaxhand import camera as C
from jaxhand import hand as H
from jaxhand import topology as T
from jaxhand.results import (
    ANGLE_FILE_COLUMNS,
    ARM_COLUMNS,
    CONFIDENCE_COLUMNS,
    KEYPOINT_COLUMNS,
    read_rows,
)

__all__ = ["FORMATS", "FLAG_COLUMNS", "export", "to_csv", "to_dlc", "to_nwb"]

FORMATS: tuple[str, ...] = ("nwb", "dlc", "csv")
"""What :func:`export` writes (``to``)."""

FLAG_COLUMNS: tuple[str, ...] = ("lost", "low_quality", "no_data")
"""quality.csv's per-frame flags that the wide CSV carries (1 set, 0 not, empty unknown)."""

_RESULT_FILES = ("run.json", "keypoints.csv", "angles.csv", "arm.csv", "quality.csv")
_ARM_POINTS = ("shoulder", "elbow", "wrist")
_REFERENCE_FRAME = (
    "camera frame of the RGB-D camera 'camera': origin at its optical centre, x to the right "
    "and y down in its image, z forward along the optical axis"
)
_CONFIDENCE_DEFINITION = (
    "jaxhand.confidence: how well the depth data supports the keypoint in this frame, in [0, 1]; "
    "0 on frames flagged lost; NaN where the result folder has none"
)
_FLAG_DOCS = {
    "lost": "1 on frames where the hand is probably lost (jaxhand.recovery), else 0",
    "no_data": "1 on frames without usable depth data near the hand (pose kept), else 0",
    "low_quality": "1 on frames whose fit is poor (quality figures past their limits), else 0",
    "reinitialised": "1 on frames where tracking was restarted from a detection, else 0",
}


# ----------------------------------------------------------------------------- reading


class _Result:
    """A result folder read for export: the rows every file has, as strings and numbers."""

    def __init__(self, out: str | Path):
        self.out = Path(out)
        if not self.out.is_dir():
            raise ValueError(f"{self.out}: not a jaxhand result folder (no such folder)")
        missing = [n for n in _RESULT_FILES if not (self.out / n).is_file()]
        if missing:
            raise ValueError(
                f"{self.out}: not a jaxhand result folder (lacks {', '.join(missing)}); "
                "jaxhand track writes one"
            )
        try:
            self.run: dict[str, Any] = json.loads((self.out / "run.json").read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise ValueError(f"{self.out / 'run.json'}: not valid JSON ({e})") from e
        tables = {n: read_rows(self.out / n) for n in _RESULT_FILES[1:]}
        n = min(len(rows) for _, rows in tables.values())
        if n == 0:
            raise ValueError(f"{self.out}: no tracked frames yet")
        self.tables = {k: (h, rows[:n]) for k, (h, rows) in tables.items()}
        frames = {k: [r[0] for r in rows] for k, (_, rows) in self.tables.items()}
        for name, f in frames.items():
            if f != frames["keypoints.csv"]:
                raise ValueError(f"{self.out}: {name} and keypoints.csv list different frames")
        self.n = n
        try:
            self.frame = np.array([int(x) for x in frames["keypoints.csv"]], np.int64)
        except ValueError as e:
            raise ValueError(f"{self.out / 'keypoints.csv'}: a frame is not a number ({e})") from e
        self.time = self.numbers("keypoints.csv", ["time"])[:, 0]
        if not np.isfinite(self.time).all():
            raise ValueError(f"{self.out / 'keypoints.csv'}: some frames have no time")

    def cells(self, file: str, columns: Sequence[str]) -> list[list[str]]:
        """Rows of ``file`` restricted to ``columns``; a column the file lacks is empty."""
        header, rows = self.tables[file]
        where = {c: i for i, c in enumerate(header)}
        idx = [where.get(c) for c in columns]
        return [[r[i] if i is not None and i < len(r) else "" for i in idx] for r in rows]

    def numbers(self, file: str, columns: Sequence[str]) -> np.ndarray:
        """(rows, len(columns)) float64 of ``file``; empty cells and absent columns are NaN."""
        cells = self.cells(file, columns)
        return np.array([[_number(x) for x in r] for r in cells], float).reshape(self.n, -1)

    @property
    def keypoints(self) -> np.ndarray:
        """(T, 21, 3) keypoints, mm, camera frame."""
        return self.numbers("keypoints.csv", KEYPOINT_COLUMNS).reshape(self.n, 21, 3)

    @property
    def confidence(self) -> np.ndarray:
        """(T, 21) confidences in [0, 1]; NaN where unknown."""
        return self.numbers("keypoints.csv", CONFIDENCE_COLUMNS)

    def intrinsics(self) -> C.Intrinsics | None:
        """The camera the run used (run.json ``intrinsics``, else ``camera``); None if neither."""
        for key in ("intrinsics", "camera"):
            if isinstance(self.run.get(key), dict):
                try:
                    return C.Intrinsics.from_dict(self.run[key])
                except ValueError as e:
                    raise ValueError(f"{self.out / 'run.json'}: {key}: {e}") from e
        return None

    @property
    def version(self) -> str:
        versions = self.run.get("versions")
        if isinstance(versions, dict) and versions.get("jaxhand"):
            return str(versions["jaxhand"])
        from jaxhand import __version__

        return __version__


def _number(x: str) -> float:
    try:
        return float(x) if x != "" else math.nan
    except ValueError:
        return math.nan


def _is_number(x: str) -> bool:
    try:
        float(x or "nan")
    except ValueError:
        return False
    return True


def _default_path(out: Path, path, suffix: str) -> Path:
    if path is not None:
        return Path(path)
    return out / "export" / f"{out.resolve().name}{suffix}"


def _cell(x: float) -> str:
    """A float as the shortest text that reads back equal; NaN as an empty cell."""
    return repr(float(x)) if math.isfinite(x) else ""


# ----------------------------------------------------------------------------- wide CSV


def to_csv(out: str | Path, path: str | Path | None = None, *, degrees: bool = False) -> Path:
    """One wide CSV of the result folder ``out`` for spreadsheets (default
    ``OUT/export/<name>.csv``); returns its path.

    Columns: ``frame, time`` (s), the keypoints ``<kp>_x, _y, _z`` (mm, camera frame) and
    ``<kp>_confidence`` ([0, 1]), the 45 joint angles and ``elbow_flexion`` (radians; with
    ``degrees`` in degrees, each name suffixed ``_deg``), the arm fit's points
    ``arm_shoulder_x`` .. ``arm_wrist_z`` (mm; arm.csv's ``shoulder_x`` .., prefixed so that
    the arm's wrist differs from the hand's ``wrist_x`` keypoint) and the flags ``lost,
    low_quality, no_data`` (1 set, 0 not). Values are the folder's, as written there (degrees
    excepted); an unknown value is an empty cell.
    """
    res = _Result(out)
    path = _default_path(res.out, path, ".csv")
    arm_points = [c for c in ARM_COLUMNS if c != "elbow_flexion"]
    angle_names = [f"{c}_deg" for c in ANGLE_FILE_COLUMNS] if degrees else list(ANGLE_FILE_COLUMNS)
    header = ["frame", "time", *KEYPOINT_COLUMNS, *CONFIDENCE_COLUMNS, *angle_names,
              *(f"arm_{c}" for c in arm_points), *FLAG_COLUMNS]  # fmt: skip
    base = res.cells("keypoints.csv", ["frame", "time", *KEYPOINT_COLUMNS, *CONFIDENCE_COLUMNS])
    if degrees:
        rad = res.numbers("angles.csv", ANGLE_FILE_COLUMNS)
        angles = [[_cell(v) for v in row] for row in np.degrees(rad)]
    else:
        angles = res.cells("angles.csv", ANGLE_FILE_COLUMNS)
    arm = res.cells("arm.csv", arm_points)
    flags = res.cells("quality.csv", FLAG_COLUMNS)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for row in zip(base, angles, arm, flags, strict=True):
            w.writerow([x for part in row for x in part])
    return path


# ----------------------------------------------------------------------------- DeepLabCut


def to_dlc(
    out: str | Path, path: str | Path | None = None, *, h5: bool | None = None
) -> list[Path]:
    """DeepLabCut-style pose files of the result folder ``out``; returns the paths written.

    The 21 keypoints are projected to image pixels with the run's intrinsics
    (``jaxhand.camera.project``: x the column, y the row, as DeepLabCut's); ``likelihood`` is
    the keypoint's confidence (0 on lost frames, NaN where unknown, which ``movement`` reads as
    unknown too). One individual, scorer ``jaxhand``, columns scorer / bodyparts / coords
    (x, y, likelihood), rows indexed by the recording's frame index.

    The CSV (default ``OUT/export/<name>_dlc.csv``; ``path`` names it, its suffix replaced) is
    always written, with the standard library: ``movement.io.load_poses.from_dlc_file`` reads
    it. The HDF5 twin (``.h5``, key ``df_with_missing``: what DeepLabCut itself writes and its
    tools read) needs pandas and PyTables: ``h5=None`` writes it when they are installed,
    ``True`` requires them (a ValueError naming ``pip install 'jaxhand[dlc]'`` otherwise),
    ``False`` skips it.
    """
    res = _Result(out)
    intr = res.intrinsics()
    if intr is None:
        raise ValueError(f"{res.out / 'run.json'}: no camera intrinsics to project with")
    uv = C.project(res.keypoints, intr)  # (T, 21, 2)
    table = np.concatenate([uv, res.confidence[..., None]], axis=-1).reshape(res.n, 21 * 3)
    base = _default_path(res.out, path, "_dlc.csv")
    csv_path = base.with_suffix(".csv")
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    names = [n for n in H.KEYPOINT_NAMES for _ in range(3)]
    coords = ["x", "y", "likelihood"] * 21
    with csv_path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["scorer", *["jaxhand"] * len(names)])
        w.writerow(["bodyparts", *names])
        w.writerow(["coords", *coords])
        for frame, row in zip(res.frame, table, strict=True):
            w.writerow([int(frame), *(_cell(v) for v in row)])
    written = [csv_path]
    if h5 is not False:
        try:
            import pandas as pd
            import tables  # noqa: F401  (pandas' HDF5 writer)
        except ImportError as e:
            if h5:
                raise ValueError(
                    f"writing DeepLabCut's .h5 needs pandas and PyTables ({e}): "
                    "pip install 'jaxhand[dlc]'"
                ) from e
            return written
        columns = pd.MultiIndex.from_arrays(
            [["jaxhand"] * len(names), names, coords], names=["scorer", "bodyparts", "coords"]
        )
        df = pd.DataFrame(table, index=res.frame, columns=columns)
        h5_path = base.with_suffix(".h5")
        df.to_hdf(h5_path, key="df_with_missing", format="table", mode="w")
        written.append(h5_path)
    return written


# ----------------------------------------------------------------------------- NWB


def _import_nwb():
    try:
        import ndx_pose
        import pynwb
        from ndx_pose import CalibratedCamera  # noqa: F401  (ndx-pose 0.4)
    except ImportError as e:
        raise ValueError(
            f"exporting to NWB needs pynwb and ndx-pose ({e}): pip install 'jaxhand[nwb]'"
        ) from e
    return pynwb, ndx_pose


def _start_time(res: _Result, given: datetime | None) -> datetime:
    """``given``, else run.json's ``started``, else run.json's modification time; with a time
    zone (a naive time is taken as local)."""
    t = given
    if t is None and isinstance(res.run.get("started"), str):
        try:
            t = datetime.fromisoformat(res.run["started"])
        except ValueError:
            t = None
    if t is None:
        t = datetime.fromtimestamp((res.out / "run.json").stat().st_mtime)
    return t if t.tzinfo is not None else t.astimezone()


def _angle_doc(name: str) -> str:
    if name == "elbow_flexion":
        return ("elbow flexion: the angle between the upper-arm and forearm directions, "
                "0 for a straight arm, in radians")  # fmt: skip
    finger, joint, kind = name.split("_")
    return (f"{kind} of the {finger} {joint.upper()} joint, in radians (angle conventions "
            "of jaxhand.hand)")  # fmt: skip


def _quality_unit(name: str) -> tuple[str, float]:
    if name.endswith("_mm"):
        return "meters", 1e-3
    if name.endswith("_ms"):
        return "seconds", 1e-3
    return "n.a.", 1.0


def _intrinsics_doc(res: _Result, intr: C.Intrinsics | None) -> str:
    if intr is None:
        return "RGB-D camera of the recording (run.json gives no intrinsics)"
    source = res.run.get("camera_source") or "run.json"
    raw = res.run.get("camera")
    unit = raw.get("depth_unit_mm") if isinstance(raw, dict) else None
    depth = f"; raw depth unit {unit} mm" if unit is not None else ""
    return (
        f"RGB-D camera of the recording (registered depth and colour), pinhole intrinsics from "
        f"{source}, pixels: fx={intr.fx:g}, fy={intr.fy:g}, cx={intr.cx:g}, cy={intr.cy:g}, "
        f"image {intr.width}x{intr.height}{depth}. JSON: {json.dumps(intr.to_dict())}"
    )


def to_nwb(
    out: str | Path,
    path: str | Path | None = None,
    *,
    session_description: str | None = None,
    subject_id: str | None = None,
    species: str = "Homo sapiens",
    sex: str | None = None,
    age: str | None = None,
    experimenter: str | Sequence[str] | None = None,
    institution: str | None = None,
    experiment_description: str | None = None,
    keywords: Sequence[str] = ("hand", "arm", "motion capture", "markerless", "RGB-D", "jaxhand"),
    identifier: str | None = None,
    session_start_time: datetime | None = None,
) -> Path:
    """An NWB file of the result folder ``out`` (default ``OUT/export/<name>.nwb``, overwritten);
    returns its path. Layout in the module doc; needs pynwb and ndx-pose (a ValueError naming
    ``pip install 'jaxhand[nwb]'`` without them).

    Positions (keypoints, arm) are stored in mm as in the folder and declared in metres
    (``unit="meters"``, ``conversion=0.001``): multiply ``data`` by ``conversion`` for SI
    units. Angles are radians. Timestamps are the recording's (seconds), shared by every series.
    ``session_start_time`` defaults to run.json's ``started`` (when tracking started, not the
    recording: pass the recording's when known). The subject (``subject_id``, ``species``,
    ``sex`` "M"/"F"/"U"/"O", ``age`` ISO 8601 such as "P35Y") is the person whose hand was
    tracked; the hand (run.json ``handedness``) is in its description and the skeleton's name,
    and the hand model's sizes are the ``hand_shape`` table.
    """
    pynwb, ndx_pose = _import_nwb()
    from pynwb.device import Device
    from pynwb.file import Subject

    res = _Result(out)
    path = _default_path(res.out, path, ".nwb")
    run, version = res.run, res.version
    hand = run.get("handedness") if run.get("handedness") in ("left", "right") else None
    recording = run.get("recording") or "?"
    nwb = pynwb.NWBFile(
        session_description=session_description
        or f"Hand and arm movement tracked by jaxhand from the RGB-D recording {recording}",
        identifier=identifier or str(uuid.uuid4()),
        session_start_time=_start_time(res, session_start_time),
        experimenter=[experimenter] if isinstance(experimenter, str) else experimenter,
        institution=institution,
        experiment_description=experiment_description,
        keywords=list(keywords) or None,
        data_collection=(
            f"Recording {recording} (format {run.get('format', '?')}, {run.get('fps', '?')} "
            f"frames/s); {res.n} frames tracked by jaxhand {version} (markerless, depth-based). "
            f"The tracker's configuration is run.json of the result folder {res.out.resolve()}."
        ),
        source_script=f"jaxhand {version} (jaxhand.export.to_nwb)",
        source_script_file_name="jaxhand/export.py",
    )
    nwb.subject = Subject(
        subject_id=subject_id,
        species=species,
        sex=sex,
        age=age,
        description=(
            f"The tracked hand: {hand or 'unknown'}. The hand model's sizes (mm) are in "
            "processing/behavior/hand_shape."
        ),
    )
    intr = res.intrinsics()
    if intr is not None:
        K = np.array([[intr.fx, 0.0, intr.cx], [0.0, intr.fy, intr.cy], [0.0, 0.0, 1.0]])
        cam = ndx_pose.CalibratedCamera(
            name="camera", description=_intrinsics_doc(res, intr), intrinsic_matrix=K
        )
    else:
        cam = Device(name="camera", description=_intrinsics_doc(res, None))
    nwb.add_device(cam)
    behavior = nwb.create_processing_module(
        name="behavior", description=f"Hand and arm movement tracked by jaxhand {version}"
    )
    skeleton = ndx_pose.Skeleton(
        name=f"{hand}_hand" if hand else "hand",
        nodes=list(H.KEYPOINT_NAMES),
        edges=np.asarray(T.BONES, np.uint8),
        subject=nwb.subject,
    )
    behavior.add(ndx_pose.Skeletons(skeletons=[skeleton]))
    series = _pose_series(res, ndx_pose)
    behavior.add(
        ndx_pose.PoseEstimation(
            name="PoseEstimation",
            pose_estimation_series=series,
            description=(
                f"21 keypoints of the {hand or 'tracked'} hand (MediaPipe order) from jaxhand's "
                "16-part hand model fitted to the depth data; camera frame, mm"
            ),
            device=cam,
            scorer=f"jaxhand {version}",
            source_software="jaxhand",
            source_software_version=version,
            skeleton=skeleton,
        )
    )
    for container in _behavior_series(res, pynwb, timestamps=series[0]):
        behavior.add(container)
    shape = _shape_table(run.get("shape"), hand)
    if shape is not None:
        behavior.add(shape)
    path.parent.mkdir(parents=True, exist_ok=True)
    with pynwb.NWBHDF5IO(str(path), mode="w") as io:
        io.write(nwb)
    return path


def _pose_series(res: _Result, ndx_pose) -> list:
    """The 21 PoseEstimationSeries (mm, declared as metres with conversion 0.001); the first
    holds the timestamps, the others link to them. A keypoint whose confidence is unknown on
    every frame (a folder written before confidences existed) gets none."""
    kp = res.keypoints.astype(np.float32).transpose(1, 0, 2).copy()  # (21, T, 3)
    conf = res.confidence.astype(np.float32).T.copy()  # (21, T)
    series: list = []
    for i, name in enumerate(H.KEYPOINT_NAMES):
        known = bool(np.isfinite(conf[i]).any())
        series.append(
            ndx_pose.PoseEstimationSeries(
                name=name,
                description=f"3D position of the {name} keypoint (MediaPipe hand landmark {i})",
                data=kp[i],
                unit="meters",
                conversion=1e-3,
                reference_frame=_REFERENCE_FRAME,
                timestamps=series[0] if series else res.time,
                confidence=conf[i] if known else None,
                confidence_definition=_CONFIDENCE_DEFINITION if known else None,
            )
        )
    return series


def _behavior_series(res: _Result, pynwb, *, timestamps) -> list:
    """``joint_angles``, ``arm`` and ``tracking_quality`` (module doc), their series linked to
    ``timestamps`` (a series holding them)."""
    from pynwb.behavior import BehavioralTimeSeries, Position, SpatialSeries

    angles = res.numbers("angles.csv", ANGLE_FILE_COLUMNS).astype(np.float32).T.copy()
    joint_angles = BehavioralTimeSeries(
        name="joint_angles",
        time_series=[
            pynwb.TimeSeries(name=name, description=_angle_doc(name), data=angles[j],
                             unit="radians", timestamps=timestamps)
            for j, name in enumerate(ANGLE_FILE_COLUMNS)
        ],
    )  # fmt: skip
    arm = res.numbers("arm.csv", ARM_COLUMNS[:9]).astype(np.float32).reshape(res.n, 3, 3)
    arm = arm.transpose(1, 0, 2).copy()  # (3 points, T, 3)
    arm_points = Position(
        name="arm",
        spatial_series=[
            SpatialSeries(name=p, description=f"{p} point of the arm fit; camera frame, mm",
                          data=arm[k], unit="meters", conversion=1e-3,
                          reference_frame=_REFERENCE_FRAME, timestamps=timestamps)
            for k, p in enumerate(_ARM_POINTS)
        ],
    )  # fmt: skip
    quality = []
    for name in res.tables["quality.csv"][0][2:]:
        if not all(_is_number(r[0]) for r in res.cells("quality.csv", [name])):
            continue  # text (segment_flags, frame_flags): not a number series
        unit, conversion = _quality_unit(name)
        quality.append(
            pynwb.TimeSeries(
                name=name,
                description=_FLAG_DOCS.get(name, f"quality.csv column {name} (jaxhand.tracker)"),
                data=res.numbers("quality.csv", [name])[:, 0],
                unit=unit,
                conversion=conversion,
                timestamps=timestamps,
            )
        )
    out = [joint_angles, arm_points]
    if quality:
        out.append(BehavioralTimeSeries(name="tracking_quality", time_series=quality))
    return out


def _shape_table(shape, hand: str | None):
    """The hand model's sizes (run.json ``shape``, mm) as an NWB table of 16 rows, the parts
    of ``jaxhand.topology.PART_NAMES``; None when run.json has no usable ``shape``."""
    from hdmf.common import DynamicTable, VectorData

    try:
        lengths = np.asarray(shape["lengths"], float).reshape(16)
        radii = np.asarray(shape["radii"], float).reshape(16).copy()
        axes = np.asarray(shape["palm_axes"], float).reshape(3)
        attach = np.asarray(shape["attachments"], float).reshape(5, 3)
    except (TypeError, KeyError, ValueError):
        return None
    radii[0] = np.nan  # unused: the palm is an ellipsoid
    attach16 = np.full((16, 3), np.nan)
    attach16[T.FINGER_PARTS[:, 0]] = attach
    axes16 = np.full((16, 3), np.nan)
    axes16[0] = axes
    docs = {
        "part": "part name (jaxhand.topology.PART_NAMES)",
        "length": "mm: the palm's (wrist to the middle finger's MCP), then each phalanx's",
        "radius": "mm: the phalanx cylinder's radius (NaN for the palm)",
        **{f"attachment_{c}": f"mm: {c} of the joint where a finger's first part attaches to "
           "the palm (palm frame, from the palm's centre); NaN for other parts" for c in "xyz"},
        **{f"palm_semi_axis_{c}": f"mm: the palm ellipsoid's semi-axis along {c} (palm row "
           "only; NaN for the others)" for c in "xyz"},
    }  # fmt: skip
    data = [list(T.PART_NAMES), lengths, radii, *attach16.T, *axes16.T]
    return DynamicTable(
        name="hand_shape",
        description=(
            f"Sizes of the subject's {hand or 'tracked'} hand in jaxhand's hand model "
            "(jaxhand.hand.HandShape), mm"
        ),
        columns=[
            VectorData(name=k, description=d, data=v)
            for (k, d), v in zip(docs.items(), data, strict=True)
        ],
    )


# ----------------------------------------------------------------------------- dispatcher


def export(out: str | Path, to: str, path: str | Path | None = None, **kw) -> list[Path]:
    """Export the result folder ``out`` to ``to`` ("nwb", "dlc" or "csv", see :data:`FORMATS`)
    with :func:`to_nwb`, :func:`to_dlc` or :func:`to_csv` (``kw`` passed on); returns the paths
    written. A ValueError for another format, a folder that is not a result, or a missing
    optional package (naming what to install)."""
    key = str(to).strip().lower()
    if key not in FORMATS:
        raise ValueError(f"cannot export to {to!r}; formats: {', '.join(FORMATS)}")
    if key == "nwb":
        return [to_nwb(out, path, **kw)]
    if key == "dlc":
        return to_dlc(out, path, **kw)
    return [to_csv(out, path, **kw)]
