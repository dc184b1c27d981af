"""A whole study tracked with one command: one task per recording on a Dask cluster.

Data flow::

    ROOT folder or LIST file --find_recordings--> [StudyRecording(name, path, problem)]
    study.toml --read_study_config--> StudyConfig (camera, tracker settings, hands, slurm)
    recordings + OUTROOT + config --plan_study--> per recording: track, resume, skip or fail
    the ones to track or resume --track_many--> one task each on the cluster (track_one in a
        worker process: open_recording with the study's camera, run.track_recording with
        resume=True into OUTROOT/<name>/) --as_completed--> one summary row each
    rows --write_summary--> OUTROOT/summary.csv (rewritten as each recording finishes)

A recording whose result is finished (run.json's ``finished`` set, ``frames_done`` its
``n_frames``, as many as the study asks) is skipped without a task, so a rerun of a finished
study computes nothing; a partial one (an interrupted run, a crashed worker or scheduler) is
resumed, which gives the files of an uninterrupted run (``run.track_recording``); a failed one
(an unreadable frame, a missing camera) is reported with its error while the others go on, and
tried again by the next run. The cluster is a LocalCluster of one single-threaded JAX process
per worker (:func:`local_workers` sizes it to the machine), an existing scheduler, or SLURM
jobs (dask-jobqueue, :func:`slurm_cluster`). Every worker uses the client's persistent
compilation cache folder (``jaxhand.compile_cache``), so only the first process on a machine
compiles. Keys of the config file and the summary's columns: docs/study.md.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import fnmatch
import json
import math
import os
import sys
import time
import tomllib
import uuid
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path

__all__ = [
    "SUMMARY_COLUMNS",
    "StudyConfig",
    "StudyRecording",
    "find_recordings",
    "local_workers",
    "plan_study",
    "read_slurm_options",
    "read_study_config",
    "check_slurm_options",
    "slurm_cluster",
    "slurm_script",
    "track_many",
    "track_one",
    "write_summary",
]

RECORDING_SUFFIXES = (".npz", ".bag", ".db3", ".mkv")
"""Files that are recordings of their own (``io.detect_format``); other files are ignored."""

SUMMARY_COLUMNS = ("name", "path", "status", "frames", "n_frames", "low_quality", "lost",
                   "no_data", "unreadable", "lost_from", "mean_outlier_share", "s_per_frame",
                   "wall_s", "hand", "result", "error", "note")  # fmt: skip
"""summary.csv's columns (docs/study.md)."""

WORKER_MEMORY = 3 * 2**30
"""Bytes of memory a local worker is sized for: a run at the default configuration peaks at
about 1.7 GB on a 640x480 recording."""

_MAX_DEPTH = 8
"""Folder levels below ROOT searched for recordings."""

_SLURM_OWN = ("jobs",)
"""[slurm] keys that are ours, not SLURMCluster's: ``jobs``, how many jobs to submit at most."""


@dataclasses.dataclass(frozen=True)
class StudyRecording:
    """One recording of a study: ``name`` (its result folder under OUTROOT, ``/`` between
    levels), its absolute ``path``, and ``problem``: why it cannot be tracked (not a
    recording, no such file), None when it can be tried."""

    name: str
    path: str
    problem: str | None = None


# ---------------------------------------------------------------------------------------------
# finding the recordings


def find_recordings(root_or_list, *, exclude: Iterable = ()) -> list[StudyRecording]:
    """The recordings of a study, sorted by name: those under a ROOT folder, or those a LIST
    file names (one path a line; blank lines and lines starting with ``#`` ignored; relative
    paths from the LIST's folder).

    Under ROOT, a file ``.npz``, ``.bag``, ``.db3`` or ``.mkv`` or a folder that
    ``io.detect_format`` (what ``open_recording`` opens by) takes for a recording is one; any
    other folder is searched in turn (subject/session layouts), and one that holds nothing is
    reported as not a recording. Hidden entries, result folders (a ``run.json`` or
    ``summary.csv`` inside) and the paths in ``exclude`` (the study's OUTROOT) are left out.
    A recording's name is its path under ROOT (or the LIST's folder; else its own name),
    without a file's suffix: it depends on nothing else, so adding recordings renames none.
    Two recordings of one name, or one whose result folder would hold another's, are
    refused (ValueError naming both)."""
    from jaxhand.io import detect_format

    src = Path(os.path.abspath(Path(root_or_list).expanduser()))
    skip = {Path(os.path.abspath(Path(p).expanduser())) for p in exclude}
    if not src.exists():
        raise ValueError(f"{src}: no such folder or LIST file")
    if src.is_file():
        if src.suffix.lower() in RECORDING_SUFFIXES:
            raise ValueError(f"{src}: is a recording, not a study: jaxhand track it, or give "
                             "the folder it is in or a LIST file naming it")  # fmt: skip
        found = _read_list(src, detect_format)
        base = src.parent
    else:
        try:
            fmt, _ = detect_format(src)
        except ValueError:
            fmt = None
        if fmt is not None:
            raise ValueError(
                f"{src}: is itself a recording ({fmt}), not a folder of recordings: "
                "jaxhand track it, or give the folder above it"
            )
        found = []
        _search(src, src, skip, detect_format, found, 0)
        if not found:
            raise ValueError(f"{src}: holds no recordings (sub-folders or .npz, .bag, .mkv "
                             "files that jaxhand can open)")  # fmt: skip
        base = src
    return _named(found, base)


def _read_list(path: Path, detect_format) -> list[tuple[Path, str | None]]:
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text LIST of recording paths") from None
    found = []
    for line in lines:
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        p = Path(os.path.abspath(path.parent / Path(text).expanduser()))
        found.append(_detect(p, detect_format))
    if not found:
        raise ValueError(f"{path}: lists no recordings (one path a line)")
    return found


def _detect(p: Path, detect_format) -> tuple[Path, str | None]:
    """(the recording ``p`` is, why it is not one to try): ``detect_format``'s root (a
    native recording's folder for its ``depth/``) and None, or ``p`` and the reason."""
    try:
        _, root = detect_format(p)
    except (OSError, ValueError) as e:
        return p, _message(e)
    return Path(os.path.abspath(root)), None


def _search(folder: Path, root: Path, skip: set, detect_format, found: list, depth: int) -> None:
    """Append (path, problem) for the recordings under ``folder`` (find_recordings)."""
    for entry in sorted(os.scandir(folder), key=lambda e: e.name):
        p = Path(entry.path)
        if entry.name.startswith(".") or p in skip:
            continue
        if entry.is_file():
            if p.suffix.lower() in RECORDING_SUFFIXES:
                found.append((p, None))
            continue
        if not entry.is_dir() or (p / "run.json").is_file() or (p / "summary.csv").is_file():
            continue
        try:
            detect_format(p)
            found.append((p, None))
            continue
        except (OSError, ValueError) as e:
            problem = _message(e)
        inside = [e for e in os.scandir(p) if not e.name.startswith(".")]
        deeper = any(e.is_dir() or Path(e.name).suffix.lower() in RECORDING_SUFFIXES
                     for e in inside)  # fmt: skip
        if deeper and depth < _MAX_DEPTH:
            _search(p, root, skip, detect_format, found, depth + 1)
        else:
            found.append((p, f"not a recording: {problem}"))


def _named(found: list[tuple[Path, str | None]], base: Path) -> list[StudyRecording]:
    by_name: dict[str, StudyRecording] = {}
    for path, problem in found:
        try:
            rel = path.relative_to(base)
        except ValueError:
            rel = Path(path.name)
        if path.is_file() or path.suffix.lower() in RECORDING_SUFFIXES:
            rel = rel.with_suffix("")
        name = rel.as_posix()
        if name in ("", ".", "summary.csv") or ".." in rel.parts:
            name = path.stem
        other = by_name.get(name)
        if other is not None:
            if other.path == str(path):
                continue  # listed twice: one recording
            raise ValueError(
                f"{path} and {other.path}: both would be tracked into OUTROOT/{name}/: "
                "rename one, or list them from a folder above both"
            )
        by_name[name] = StudyRecording(name, str(path), problem)
    names = sorted(by_name)
    for a, b in zip(names, names[1:], strict=False):
        if b.startswith(a + "/"):
            raise ValueError(
                f"{by_name[b].path}: its result OUTROOT/{b}/ would lie inside that of "
                f"{by_name[a].path}: list them from another folder"
            )
    return [by_name[n] for n in names]


# ---------------------------------------------------------------------------------------------
# the study's settings

_CAMERA_KEYS = ("preset", "fx", "fy", "cx", "cy", "depth_unit", "fps")
_TRACKER_KEYS = ("hypotheses", "thesis", "collision", "refine", "predict", "self_occlusion",
                 "recovery", "frames", "skip_bad_frames", "colour_model", "hand")  # fmt: skip
_SUBJECT_KEYS = ("hand", "shape")
_TABLES = ("camera", "tracker", "subjects", "slurm")


@dataclasses.dataclass(frozen=True)
class StudyConfig:
    """A study's settings (docs/study.md), as ``jaxhand track``'s options say them.

    Camera: ``camera`` a preset's name or a camera.json path, ``fx fy cx cy`` (px) and
    ``depth_unit`` (mm per count) overrides, ``fps`` for recordings without timestamps.
    Tracker: ``hypotheses`` (D, T, P), ``thesis``, ``collision``, ``refine``, ``predict``
    (0-1), ``self_occlusion`` (mm), ``recovery`` (``cli._tracker_config`` maps them),
    ``frames`` (track only the first N), ``skip_bad_frames``, ``colour_model``, ``hand``.
    ``subjects``: (pattern, {"hand", "shape"}) pairs; a pattern is a recording's name, a
    folder above it or a glob. ``slurm``: SLURMCluster's options. ``path``: the file read.
    """

    camera: str | None = None
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    depth_unit: float | None = None
    fps: float = 30.0
    hypotheses: tuple[int, int, int] | None = None
    thesis: bool = False
    collision: bool = True
    refine: bool = False
    predict: float | None = None
    self_occlusion: float | None = None
    recovery: bool = True
    frames: int | None = None
    skip_bad_frames: bool = False
    colour_model: str | None = None
    hand: str | None = None
    subjects: tuple[tuple[str, dict], ...] = ()
    slurm: dict = dataclasses.field(default_factory=dict)
    path: str | None = None

    def tracker_config(self):
        """The ``TrackerConfig`` ``jaxhand track`` runs with these settings."""
        import argparse

        from jaxhand.cli import _tracker_config

        args = argparse.Namespace(
            thesis=self.thesis,
            hypotheses=",".join(map(str, self.hypotheses)) if self.hypotheses else None,
            no_collision=not self.collision,
            refine=self.refine,
            predict=self.predict,
            self_occlusion=self.self_occlusion,
            no_recovery=not self.recovery,
        )
        return _tracker_config(args)

    def camera_spec(self):
        """The camera as ``jaxhand track``'s camera options say it (an ``io.CameraSpec``):
        a recording that says nothing of its camera is refused unless this says it."""
        from jaxhand.io import CameraSpec

        return CameraSpec.parse(self.camera, required=True, fx=self.fx, fy=self.fy, cx=self.cx,
                                cy=self.cy, depth_unit_mm=self.depth_unit)  # fmt: skip

    def subject(self, name: str) -> tuple[str, dict] | None:
        """The ``[subjects]`` entry of the recording ``name``: (pattern, settings), None when
        none matches; a ValueError when several do."""
        hits = [(key, s) for key, s in self.subjects if _matches(key, name)]
        if len(hits) > 1:
            where = f"{self.path}: " if self.path else ""
            raise ValueError(f"{where}recording {name} matches several [subjects] entries "
                             f"({', '.join(k for k, _ in hits)}): make them distinct")  # fmt: skip
        return hits[0] if hits else None

    def hand_for(self, name: str) -> str | None:
        """The hand to track in ``name``: its subject's, else the study's (None: as
        ``jaxhand track`` chooses, from init.json or detected)."""
        entry = self.subject(name)
        return entry[1].get("hand", self.hand) if entry else self.hand

    def shape_for(self, name: str) -> str | None:
        """The shape file of ``name``'s subject (``jaxhand track --shape``), None without one."""
        entry = self.subject(name)
        return entry[1].get("shape") if entry else None

    def tracker_config_for(self, name: str):
        """The ``TrackerConfig`` ``name`` is tracked with: :meth:`tracker_config`, not fitting
        the hand's proportions where its subject's shape is given (as ``--shape`` does)."""
        import dataclasses

        config = self.tracker_config()
        return dataclasses.replace(config, fit_shape=False) if self.shape_for(name) else config


def _matches(pattern: str, name: str) -> bool:
    return name == pattern or name.startswith(pattern + "/") or fnmatch.fnmatchcase(name, pattern)


def _read_toml(path, what: str) -> tuple[Path, dict]:
    """(absolute path, contents) of a TOML file; a ValueError naming it, as ``what``, when it
    is missing or not TOML."""
    path = Path(os.path.abspath(Path(path).expanduser()))
    if not path.is_file():
        raise ValueError(f"{path}: no such {what}")
    try:
        return path, tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not a TOML file: {e}") from None


def read_study_config(path) -> StudyConfig:
    """Read a study's TOML file (docs/study.md) into a :class:`StudyConfig`; paths in it are
    taken from its folder. A ValueError naming the file and the key for anything wrong: a
    syntax error, an unknown table or key, a value of the wrong kind or out of range, an
    unknown camera preset; the tracker settings are checked by building them."""
    path, data = _read_toml(path, "study config file")
    _known(path, "", data, _TABLES)
    for table in _TABLES:
        if table in data and not isinstance(data[table], dict):
            raise ValueError(f"{path}: [{table}] must be a table ([{table}] then key = value)")
    cam, trk = data.get("camera", {}), data.get("tracker", {})
    _known(path, "camera", cam, _CAMERA_KEYS)
    _known(path, "tracker", trk, _TRACKER_KEYS)
    where = path.parent
    kw: dict = {"path": str(path)}
    check = _Checker(path)
    if "preset" in cam:
        preset = check.text("camera", "preset", cam["preset"])
        looks_like_file = preset.lower().endswith(".json") or (where / preset).is_file()
        kw["camera"] = str(where / preset) if looks_like_file else preset
    for key in ("fx", "fy", "depth_unit"):
        if key in cam:
            kw[key] = check.number("camera", key, cam[key], 0.0, strict=True)
    for key in ("cx", "cy"):
        if key in cam:
            kw[key] = check.number("camera", key, cam[key], 0.0)
    if "fps" in cam:
        kw["fps"] = check.number("camera", "fps", cam["fps"], 0.0, strict=True)
    if "hypotheses" in trk:
        kw["hypotheses"] = check.hypotheses(trk["hypotheses"])
    for key in ("thesis", "collision", "refine", "recovery", "skip_bad_frames"):
        if key in trk:
            kw[key] = check.flag("tracker", key, trk[key])
    if "predict" in trk:
        v = trk["predict"]
        kw["predict"] = float(v) if isinstance(v, bool) else check.number("tracker", "predict",
                                                                          v, 0.0, 1.0)  # fmt: skip
    if "self_occlusion" in trk:
        v = trk["self_occlusion"]
        if isinstance(v, bool):
            kw["self_occlusion"] = 5.0 if v else None
        else:
            kw["self_occlusion"] = check.number("tracker", "self_occlusion", v, 0.0)
    if "frames" in trk:
        kw["frames"] = check.whole("tracker", "frames", trk["frames"])
    if "colour_model" in trk:
        kw["colour_model"] = str(where / check.text("tracker", "colour_model",
                                                    trk["colour_model"]))  # fmt: skip
    if "hand" in trk:
        kw["hand"] = check.hand("tracker", trk["hand"])
    subjects = []
    for key, entry in data.get("subjects", {}).items():
        table = f'subjects."{key}"'
        if not isinstance(entry, dict):
            raise ValueError(f"{path}: [{table}] must be a table (hand = ..., shape = ...)")
        _known(path, table, entry, _SUBJECT_KEYS)
        settings = {}
        if "hand" in entry:
            settings["hand"] = check.hand(table, entry["hand"])
        if "shape" in entry:
            settings["shape"] = str(where / check.text(table, "shape", entry["shape"]))
        subjects.append((key, settings))
    kw["subjects"] = tuple(subjects)
    kw["slurm"] = dict(data.get("slurm", {}))  # checked when used (dask-jobqueue is an extra)
    config = StudyConfig(**kw)
    try:
        config.tracker_config()
        config.camera_spec()
    except ValueError as e:
        raise ValueError(f"{path}: {_message(e)}") from None
    return config


def _known(path: Path, table: str, data: dict, keys: Sequence[str]) -> None:
    bad = sorted(set(data) - set(keys))
    if bad:
        where = f"[{table}] " if table else ""
        what = "tables" if not table else "keys"
        raise ValueError(f"{path}: unknown {where}key {bad[0]!r}; the {what} are "
                         f"{', '.join(keys)} (docs/study.md)")  # fmt: skip


class _Checker:
    """Type and range checks of a config file's values, each refusal naming file and key."""

    def __init__(self, path: Path):
        self.path = path

    def fail(self, table: str, key: str, want: str, value) -> None:
        raise ValueError(f"{self.path}: [{table}] {key} must be {want}, got {value!r}")

    def text(self, table, key, v) -> str:
        if not isinstance(v, str) or not v.strip():
            self.fail(table, key, "a text", v)
        return v.strip()

    def flag(self, table, key, v) -> bool:
        if not isinstance(v, bool):
            self.fail(table, key, "true or false", v)
        return v

    def whole(self, table, key, v) -> int:
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            self.fail(table, key, "a whole number of at least 1", v)
        return int(v)

    def number(self, table, key, v, low, high=None, *, strict=False) -> float:
        ok = isinstance(v, int | float) and not isinstance(v, bool)
        ok = ok and (v > low if strict else v >= low) and (high is None or v <= high)
        if not ok:  # NaN too
            want = f"{low:g} to {high:g}" if high is not None else (
                f"more than {low:g}" if strict else f"{low:g} or more")  # fmt: skip
            self.fail(table, key, f"a number {want}", v)
        return float(v)

    def hand(self, table, v) -> str:
        if v not in ("left", "right"):
            self.fail(table, "hand", '"left" or "right"', v)
        return v

    def hypotheses(self, v) -> tuple[int, int, int]:
        items = v.split(",") if isinstance(v, str) else v
        try:
            if not isinstance(items, list | tuple) or len(items) != 3:
                raise ValueError
            d, t, p = (int(x) if not isinstance(x, bool | float) else None for x in items)
            if min(d, t, p) < 1:
                raise ValueError
        except (TypeError, ValueError):
            self.fail("tracker", "hypotheses", 'three whole numbers D,T,P of at least 1 (e.g. '
                      '"20,5,81" or [20, 5, 81])', v)  # fmt: skip
        return d, t, p


# ---------------------------------------------------------------------------------------------
# SLURM


def read_slurm_options(path) -> dict:
    """The ``[slurm]`` table of a TOML file (a study config, or a file of the cluster's own),
    checked (:func:`slurm_cluster`)."""
    path, data = _read_toml(path, "file of SLURM options")
    if not isinstance(data.get("slurm"), dict):
        raise ValueError(f"{path}: no [slurm] table (its keys are SLURMCluster's options)")
    return check_slurm_options(data["slurm"], path)


def _slurm_keys() -> set[str]:
    """SLURMCluster's own options (dask-jobqueue's signatures, so that its version decides)."""
    import inspect

    try:
        from dask_jobqueue.core import Job, JobQueueCluster
        from dask_jobqueue.slurm import SLURMJob
    except ImportError:
        raise ValueError("--slurm needs dask-jobqueue: pip install 'jaxhand[slurm]'") from None
    keys = set()
    for f in (Job.__init__, SLURMJob.__init__, JobQueueCluster.__init__):
        keys |= {n for n, p in inspect.signature(f).parameters.items()
                 if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)}  # fmt: skip
    return keys - {"self", "scheduler", "job_cls", "loop", "asynchronous", "config_name",
                   "security", "n_workers"}  # fmt: skip


def check_slurm_options(table: dict, where=None) -> dict:
    """SLURM options checked: SLURMCluster's keys and ``jobs``, whole numbers and texts where
    they must be, ``cores`` and ``memory`` given (here or in dask-jobqueue's own config); a
    ValueError naming ``where`` (the file) and the key otherwise."""
    path = where or "the SLURM options"
    known = _slurm_keys()
    bad = sorted(set(table) - known - set(_SLURM_OWN))
    if bad:
        raise ValueError(f"{path}: unknown [slurm] key {bad[0]!r}: the keys are dask-jobqueue "
                         f"SLURMCluster's options (cores, memory, queue, account, walltime, "
                         f"job_extra_directives, ...) and jobs")  # fmt: skip
    check = _Checker(path)
    options = dict(table)
    for key in ("cores", "processes", "jobs"):
        if key in options:
            options[key] = check.whole("slurm", key, options[key])
    for key in ("memory", "walltime", "queue", "account"):
        if key in options:
            check.text("slurm", key, options[key])
    for key in ("job_extra_directives", "job_script_prologue", "worker_extra_args",
                "job_directives_skip"):  # fmt: skip
        v = options.get(key)
        if v is not None and not (isinstance(v, list) and all(isinstance(x, str) for x in v)):
            check.fail("slurm", key, "a list of texts", v)
    import dask

    for key in ("cores", "memory"):
        if key not in options and dask.config.get(f"jobqueue.slurm.{key}", None) is None:
            raise ValueError(f"{path}: [slurm] wants {key} (per job: e.g. cores = 4, memory = "
                             f'"16GB"), or dask-jobqueue\'s jobqueue.slurm.{key}')  # fmt: skip
    return options


def slurm_cluster(options: dict, *, where=None, **extra):
    """A dask-jobqueue ``SLURMCluster`` of ``options`` (checked first, refusals naming
    ``where``; ``jobs`` left out: scale it). Each job's workers are single-threaded processes
    (``processes`` defaults to ``cores``), and XLA does not preallocate a GPU's memory
    (several processes share it). ``extra``: more SLURMCluster arguments."""
    options = check_slurm_options(options, where)
    from dask_jobqueue import SLURMCluster

    options = {k: v for k, v in options.items() if k not in _SLURM_OWN}
    if "processes" not in options and "cores" in options:
        options["processes"] = options["cores"]
    prologue = list(options.get("job_script_prologue") or [])
    options["job_script_prologue"] = [*prologue, "export XLA_PYTHON_CLIENT_PREALLOCATE=false"]
    return SLURMCluster(**options, **extra)


def slurm_script(config) -> str:
    """The job script ``--slurm`` submits for ``config`` (a :class:`StudyConfig` or a dict of
    SLURM options), its scheduler's address written ``SCHEDULER_ADDRESS`` (the real one is
    known once the study runs). A scheduler is started on this machine to make it, and
    stopped; nothing is submitted."""
    where = None
    if isinstance(config, StudyConfig):
        options, where = config.slurm, config.path or "the study config"
        if not options:
            raise ValueError(f"{where}: no [slurm] table (cores, memory, ... of each job)")
    else:
        options = dict(config)
    with slurm_cluster(options, where=where,
                       scheduler_options={"dashboard_address": ":0"}) as cluster:  # fmt: skip
        return cluster.job_script().replace(cluster.scheduler_address, "SCHEDULER_ADDRESS")


# ---------------------------------------------------------------------------------------------
# planning: what each recording needs


def _normal(obj):
    from jaxhand.results import _json_default

    return json.loads(json.dumps(obj, default=_json_default))


def plan_study(recordings: Sequence[StudyRecording], out_root, config: StudyConfig) -> list[dict]:
    """What each recording needs, without tracking: a dict per recording with ``name``,
    ``path``, ``result`` (OUTROOT/<name>), ``action`` — ``track`` (no result yet), ``resume``
    (a partial result), ``skip`` (finished) or ``fail`` — and ``error`` (why it fails: not a
    recording, a result of another recording or other tracker settings), ``note``,
    ``frames_done``. A result is finished when run.json says ``finished``, ``frames_done`` is
    its ``n_frames``, and those are all the frames the study asks for."""
    out_root = Path(os.path.abspath(Path(out_root).expanduser()))
    plan = []
    for r in recordings:
        out = out_root / r.name
        item = {"name": r.name, "path": r.path, "result": str(out), "action": "track",
                "error": "", "note": "", "frames_done": 0,
                "hand": config.hand_for(r.name)}  # fmt: skip
        plan.append(item)
        if r.problem:
            item.update(action="fail", error=r.problem)
            continue
        run_path = out / "run.json"
        if not run_path.is_file():
            continue
        try:
            run = json.loads(run_path.read_text())
            if not isinstance(run, dict):
                raise ValueError("not a JSON object")
        except (ValueError, UnicodeDecodeError) as e:
            item.update(action="fail", error=f"{run_path}: not readable ({_message(e)}): "
                        "remove the folder to track it afresh")  # fmt: skip
            continue
        before = run.get("recording")
        if before and before != r.path:
            item.update(action="fail", error=f"{out}: holds a result of {before}, not of "
                        f"{r.path}: remove it, or choose another OUTROOT")  # fmt: skip
            continue
        settings = _normal(config.tracker_config_for(r.name).to_dict())
        if "config" in run and _normal(run["config"]) != settings:
            item.update(action="fail", error=f"{out}: was tracked with other tracker settings "
                        "than the study's: remove it to track it again with these, or choose "
                        "another OUTROOT")  # fmt: skip
            continue
        hand = item["hand"]
        if hand and run.get("handedness") not in (None, hand):
            error = (f"{out}: tracked the {run['handedness']} hand, the study says the "
                     f"{hand}: remove it, or correct the study config")  # fmt: skip
            item.update(action="fail", error=error)
            continue
        done = int(run.get("frames_done") or 0)
        item["frames_done"] = done
        wanted = run.get("recording_frames")
        if isinstance(wanted, int) and config.frames:
            wanted = min(wanted, config.frames)
        finished = (bool(run.get("finished")) and done == run.get("n_frames")
                    and isinstance(wanted, int) and done >= wanted)  # fmt: skip
        item["action"] = "skip" if finished else "resume"
    return plan


# ---------------------------------------------------------------------------------------------
# one recording, in a worker

_cache_set = False


def _use_cache(folder: str | None) -> None:
    """Point this process's JAX at the study's compilation cache (once: the first call
    decides, before this process compiles anything)."""
    global _cache_set
    if _cache_set:
        return
    _cache_set = True
    if folder is not None:
        from jaxhand import compile_cache

        compile_cache.enable(folder)


def track_one(name: str, path: str, out: str, config: StudyConfig,
              cache_dir: str | None = None) -> dict:  # fmt: skip
    """Track one recording of a study into ``out`` (resuming what is there), as
    ``jaxhand track --resume`` does with the study's settings, and return its summary row
    (:data:`SUMMARY_COLUMNS`; status ``done`` or ``failed`` with the error). Runs in a
    worker: every error is caught and reported, so that the study goes on."""
    import traceback

    t0 = time.perf_counter()
    _use_cache(cache_dir)
    hand = config.hand_for(name)
    notes = []
    rec = None
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("default")
        try:
            from jaxhand.io import open_recording
            from jaxhand.io.plausible import depth_unit_problem
            from jaxhand.run import track_recording

            on_error = "skip" if config.skip_bad_frames else "raise"
            rec = open_recording(path, intrinsics=config.camera_spec(), fps=config.fps,
                                 on_error=on_error)  # fmt: skip
            problem = depth_unit_problem(rec)
            if problem:
                raise ValueError(problem)
            track_recording(rec, out, config=config.tracker_config_for(name), resume=True,
                            stop=config.frames, progress=False, hand=hand,
                            colour_model=config.colour_model,
                            shape=config.shape_for(name))  # fmt: skip
            status, error, trace = "done", "", ""
        except Exception as e:  # reported in the summary; the other recordings go on
            status, error, trace = "failed", _study_words(_message(e), e), traceback.format_exc()
        finally:
            if rec is not None:
                with contextlib.suppress(Exception):
                    rec.close()
    notes += sorted({" ".join(str(w.message).split()) for w in seen if _ours(w)})
    row = _row(name, path, out, status, error=error, note="; ".join(n for n in notes if n),
               wall_s=time.perf_counter() - t0, hand=hand)  # fmt: skip
    row["traceback"] = trace
    return row


def _ours(w: warnings.WarningMessage) -> bool:
    """A warning of jaxhand's own (a reader's, the tracker's), worth a note in the summary."""
    from jaxhand.io import RecordingWarning

    return issubclass(w.category, RecordingWarning) or (
        issubclass(w.category, UserWarning) and f"{os.sep}jaxhand{os.sep}" in str(w.filename)
    )


def _study_words(text: str, e: BaseException) -> str:
    """An error in a study's words: the command line's flags named as config keys too."""
    if not isinstance(e, OSError | ValueError):
        return f"{type(e).__name__}: {text}"
    if "--camera" in text or "--fx" in text or "--depth-unit" in text:
        text += " (in the study config: [camera] preset, fx, fy, cx, cy, depth_unit)"
    return text


def _row(name, path, out, status, *, error="", note="", wall_s=None, hand=None) -> dict:
    """A summary row, from what the result folder ``out`` holds (if anything)."""
    from jaxhand.run import run_health

    out = Path(out)
    run = {}
    with contextlib.suppress(OSError, ValueError):
        run = json.loads((out / "run.json").read_text())
    health = run.get("health") if isinstance(run.get("health"), dict) else None
    if health is None and (out / "quality.csv").is_file():
        health = run_health(out / "quality.csv")
    health = health or {}
    timings = run.get("timings") or {}
    host, device = timings.get("host_s_per_frame"), timings.get("device_s_per_frame")
    return {
        "name": name,
        "path": path,
        "status": status,
        "frames": health.get("frames", run.get("frames_done", "")),
        "n_frames": run.get("n_frames", ""),
        "low_quality": health.get("low_quality", ""),
        "lost": health.get("lost", ""),
        "no_data": health.get("no_data", ""),
        "unreadable": health.get("unreadable", ""),
        "lost_from": "" if health.get("lost_from") is None else health["lost_from"],
        "mean_outlier_share": _mean_outlier_share(out / "quality.csv"),
        "s_per_frame": "" if host is None or device is None else round(host + device, 4),
        "wall_s": "" if wall_s is None else round(wall_s, 2),
        "hand": run.get("handedness") or hand or "",
        "result": str(out),
        "error": error,
        "note": note,
    }


def _mean_outlier_share(quality_csv: Path):
    """The mean of quality.csv's ``outlier_share`` over the frames that have one ('' if
    none): the share of hand points > 5 mm from the model."""
    if not quality_csv.is_file():
        return ""
    with quality_csv.open(newline="") as f:
        values = [float(r["outlier_share"]) for r in csv.DictReader(f)
                  if r.get("outlier_share") not in (None, "")]  # fmt: skip
    values = [v for v in values if math.isfinite(v)]
    return round(sum(values) / len(values), 4) if values else ""


# ---------------------------------------------------------------------------------------------
# the study


def local_workers() -> tuple[int, int]:
    """(workers, bytes of memory each) for a LocalCluster on this machine: one process per
    core (a process's host work, the segmentation, runs on one core, so more processes keep
    the cores busy; docs/study.md), as many as :data:`WORKER_MEMORY` fits in its memory (cgroup
    limits included)."""
    from dask.system import CPU_COUNT
    from distributed.system import MEMORY_LIMIT

    n = max(1, min(int(CPU_COUNT), int(MEMORY_LIMIT // WORKER_MEMORY)))
    return n, int(MEMORY_LIMIT // n)


def write_summary(rows: Sequence[dict], path) -> Path:
    """Write summary rows (:data:`SUMMARY_COLUMNS`, sorted by name) to ``path`` as CSV, whole
    or not at all (through a temporary file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, SUMMARY_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for row in sorted(rows, key=lambda r: r["name"]):
            w.writerow({k: _cell(row.get(k, "")) for k in SUMMARY_COLUMNS})
    os.replace(tmp, path)
    return path


def _cell(v):
    return " ".join(v.split()) if isinstance(v, str) else v


_DEFAULT_CACHE = object()


def track_many(
    recordings,
    out_root,
    *,
    config: StudyConfig | str | os.PathLike | None = None,
    client=None,
    workers: int | None = None,
    scheduler: str | None = None,
    slurm: dict | None = None,
    progress: bool = True,
    cache_dir=_DEFAULT_CACHE,
    dashboard: str = ":8787",
) -> list[dict]:
    """Track a study's ``recordings`` (a ROOT folder or LIST file, or :func:`find_recordings`'s
    list) into ``out_root``/<name>/, one task per recording, and return the summary rows also
    written to ``out_root/summary.csv`` (sorted by name; rewritten as each finishes).

    Finished results are skipped and partial ones resumed (:func:`plan_study`); a recording
    that fails is reported with its error and the others go on. The cluster: ``client``, an
    open ``distributed.Client``; else ``scheduler``, an address to connect to; else ``slurm``,
    SLURMCluster options (:func:`slurm_cluster`; up to their ``jobs`` jobs); else a
    LocalCluster of ``workers`` single-threaded processes (default :func:`local_workers`),
    its dashboard at ``dashboard``. No cluster is started when nothing is to be tracked.
    ``config``: a StudyConfig, or a study.toml to read (default: the defaults of
    ``jaxhand track``). ``cache_dir``: the workers' compilation cache folder (default
    ``compile_cache.cache_dir()`` of this process; None: none). ``progress``: a bar over the
    recordings and the dashboard's address on stderr."""
    from jaxhand import compile_cache

    if config is None:
        config = StudyConfig()
    elif not isinstance(config, StudyConfig):
        config = read_study_config(config)
    out_root = Path(os.path.abspath(Path(out_root).expanduser()))
    if out_root.exists() and not out_root.is_dir():
        raise ValueError(f"{out_root}: is a file, not a folder for the study's results")
    if isinstance(recordings, str | os.PathLike):
        recordings = find_recordings(recordings, exclude=[out_root])
    if cache_dir is _DEFAULT_CACHE:
        cache_dir = compile_cache.cache_dir()
    cache = None if cache_dir is None else str(cache_dir)
    plan = plan_study(recordings, out_root, config)
    rows = {}
    for item in plan:
        if item["action"] in ("skip", "fail"):
            status = "skipped" if item["action"] == "skip" else "failed"
            rows[item["name"]] = _row(item["name"], item["path"], item["result"], status,
                                      error=item["error"], note=item["note"],
                                      hand=item["hand"])  # fmt: skip
    todo = [item for item in plan if item["action"] in ("track", "resume")]
    for item in todo:
        rows[item["name"]] = _row(item["name"], item["path"], item["result"], "pending",
                                  note=item["note"], hand=item["hand"])  # fmt: skip
    summary = out_root / "summary.csv"
    out_root.mkdir(parents=True, exist_ok=True)
    write_summary(list(rows.values()), summary)
    if not todo:
        return sorted(rows.values(), key=lambda r: r["name"])
    from jaxhand.run import Progress

    bar = Progress(len(plan), label="study", enabled=progress, unit="recordings",
                   per_hour=True)  # fmt: skip
    with _client(client, scheduler, slurm, workers, len(todo), dashboard) as c:
        if progress:
            _say_dashboard(c)
        futures = {}
        for item in todo:
            key = f"track-{item['name'].replace('/', '-')}-{uuid.uuid4().hex[:8]}"
            fut = c.submit(track_one, item["name"], item["path"], item["result"], config,
                           cache, key=key, pure=False)  # fmt: skip
            futures[fut] = item
        from distributed import as_completed

        done = len(plan) - len(todo)
        bar.update(done)
        try:
            for fut in as_completed(list(futures)):
                item = futures[fut]
                try:
                    row = fut.result()
                except Exception as e:  # the worker died (KilledWorker), or the scheduler
                    row = _row(item["name"], item["path"], item["result"], "failed",
                               error=_study_words(_message(e), e), note=item["note"],
                               hand=item["hand"])  # fmt: skip
                rows[item["name"]] = row
                write_summary(list(rows.values()), summary)
                done += 1
                bar.update(done, f"{item['name']} {row['status']}")
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise
        finally:
            bar.close()
            write_summary(list(rows.values()), summary)
    return sorted(rows.values(), key=lambda r: r["name"])


def _say_dashboard(client) -> None:
    link = getattr(client, "dashboard_link", None)
    if not link:
        return
    try:
        import bokeh  # noqa: F401 (the dashboard's pages need it)

        extra = ""
    except ImportError:
        extra = " (its pages need bokeh: pip install bokeh)"
    print(f"dashboard: {link}{extra}", file=sys.stderr)


@contextlib.contextmanager
def _client(client, scheduler, slurm, workers, n_tasks, dashboard):
    """The Client to run on (module doc), and whatever was started for it closed after."""
    if client is not None:
        yield client
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ValueError("track-many needs Dask: pip install 'jaxhand[dask]'") from None

    if scheduler is not None:
        with Client(scheduler) as c:
            yield c
        return
    if slurm is not None:
        with slurm_cluster(slurm) as cluster:
            per_job = int(slurm.get("processes") or slurm.get("cores") or 1)
            jobs = min(int(slurm.get("jobs", 1)), -(-n_tasks // per_job))
            cluster.scale(jobs=jobs)
            print(f"submitted {jobs} SLURM job(s) of {per_job} worker(s); the recordings "
                  "wait for them", file=sys.stderr)  # fmt: skip
            with Client(cluster) as c:
                yield c
        return
    n, memory = local_workers()
    if workers is not None:
        if int(workers) < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        n, memory = int(workers), int(memory * n // int(workers))
    n = min(n, n_tasks)
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, memory_limit=memory,
                      dashboard_address=dashboard,
                      env={"XLA_PYTHON_CLIENT_PREALLOCATE": "false"}) as cluster:  # fmt: skip
        with Client(cluster) as c:
            yield c


def _message(e: BaseException) -> str:
    """An error as one line (as the command line says it)."""
    from jaxhand.cli import _message as one_line

    return one_line(e)
