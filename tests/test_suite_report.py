"""The suite report's figures: frames to recover, pooling over frames, the factor breakdown."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
suite_report = pytest.importorskip("suite_report")


def test_frames_to_recover_count_a_bad_stretch_until_the_next_good_frame():
    grades = ["GOOD", "BAD", "BAD", "OK", "GOOD", "BAD", "GOOD", "BAD"]
    assert suite_report.recover_frames(grades) == (4, 2.0)  # stretches of 3 and 1; the last open
    assert suite_report.recover_frames(["GOOD"] * 3) == (0, None)


def _row(camera, errors, grades):
    factors = dict.fromkeys(suite_report.FACTORS, "x")
    factors["camera"] = camera
    return {"factors": factors, "frame_errors": errors, "grades": grades, "frames": len(grades),
            "mean_mm": sum(errors) / len(errors), "bend_error_deg": 10.0}  # fmt: skip


def test_pooled_figures_weigh_every_frame_and_the_breakdown_splits_by_value():
    a = _row("d435", [2.0, 4.0], ["GOOD", "GOOD"])
    b = _row("tof", [30.0, 50.0, 70.0, 10.0], ["BAD", "BAD", "OK", "GOOD"])
    pooled = suite_report._pool([a, b])
    assert pooled["frames"] == 6 and pooled["mean_mm"] == pytest.approx(166.0 / 6)
    assert pooled["good"] == pytest.approx(3 / 6) and pooled["bad"] == pytest.approx(2 / 6)
    assert pooled["worst_mm"] == pytest.approx(40.0)
    by = suite_report.breakdown([a, b])["camera"]
    assert by["d435"]["mean_mm"] == pytest.approx(3.0) and by["tof"]["bad"] == pytest.approx(0.5)
    assert suite_report.breakdown([a, b])["motion"]["x"]["recordings"] == 2


def test_refine_changes_reach_the_benchmarks_configuration_and_its_name():
    """``accuracy.py --refine KEY=VALUE``: each VALUE a Python literal, applied by
    ``RefineConfig.replace`` beside the draw's seed, and named in the results' tag."""
    import argparse

    import accuracy

    changes = accuracy.refine_changes(["collision=None", "starts__abductions=(-0.3, 0.3)"])
    assert changes == {"collision": None, "starts__abductions": (-0.3, 0.3)}
    cfg = accuracy.config_for("refine", 2, (20, 5, 81), refine=changes).step.refine
    assert cfg.collision is None and cfg.starts.abductions == (-0.3, 0.3)
    assert cfg.data.seed == 2
    args = argparse.Namespace(config="refine", calibration=None, refine=["steps=12"])
    assert accuracy.config_tag(args, (20, 5, 81)) == "refine_steps-12"
    for bad in (["steps"], ["steps=twelve"], ["=3"]):
        with pytest.raises(ValueError):
            accuracy.refine_changes(bad)
