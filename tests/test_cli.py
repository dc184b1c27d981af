"""The command line: subcommands run as a user would call them."""

import dataclasses
import subprocess
import sys

import numpy as np

from jaxhand.camera import KINECT_V1
from jaxhand.cli import main
from jaxhand.io import write_recording


def test_info_prints_summary(tmp_path, capsys):
    frames = [np.full((480, 640), 900.0 + i, np.float32) for i in range(3)]
    write_recording(tmp_path / "rec", frames, KINECT_V1)
    assert main(["info", str(tmp_path / "rec")]) == 0
    out = capsys.readouterr().out
    assert "3" in out and "native" in out


def test_bad_path_is_a_clear_error(tmp_path, capsys):
    assert main(["info", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err
    assert "nothing" in err and "error" in err


def test_entry_point_help():
    out = subprocess.run(
        [sys.executable, "-m", "jaxhand.cli", "--help"], capture_output=True, text=True, check=True
    ).stdout
    assert "info" in out


def test_tracking_switches_build_the_configuration():
    """The track command's switches map onto the configuration: without any, the default (the
    best: refinement and motion model on); ``--thesis`` the thesis's, to which ``--refine`` and
    ``--predict`` add those back."""
    from jaxhand.cli import _tracker_config, build_parser
    from jaxhand.tracker import TrackerConfig

    parse = build_parser().parse_args
    plain = _tracker_config(parse(["track", "REC", "--out", "OUT"]))
    assert plain == TrackerConfig() and plain.step.refinement and plain.prediction == 1.0
    thesis = _tracker_config(parse(["track", "REC", "--out", "OUT", "--thesis"]))
    assert thesis == TrackerConfig.thesis()
    assert not thesis.step.refinement and thesis.prediction == 0.0
    back = _tracker_config(parse(["track", "REC", "--out", "OUT", "--thesis", "--refine",
                                  "--predict"]))  # fmt: skip
    assert back == dataclasses.replace(plain, recovery=thesis.recovery)  # the thesis: no recovery
    assert not thesis.recovery.enabled and plain.recovery.enabled
    bare = _tracker_config(parse(["track", "R", "--out", "O", "--no-recovery"]))
    assert not bare.recovery.enabled
    small = _tracker_config(parse(["track", "REC", "--out", "OUT", "--hypotheses", "4,1,9"]))
    assert small.step.hypotheses.n == 36 and small.step.refinement
    args = ["track", "REC", "--out", "OUT", "--hypotheses", "4,1,9", "--refine", "--predict"]
    cfg = _tracker_config(parse([*args, "--self-occlusion"]))
    assert cfg.step.hypotheses.n == 36 and cfg.step.refinement and cfg.prediction == 1.0
    assert cfg.step.evidence.self_occlusion and cfg.step.evidence.self_occlusion_margin_mm == 5.0
    cfg = _tracker_config(parse([*args, "--self-occlusion", "8"]))
    assert cfg.step.evidence.self_occlusion_margin_mm == 8.0
    assert not cfg.step.evidence.occlusion
