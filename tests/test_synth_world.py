"""Randomised worlds: drawn from a seed, within their ranges, written deterministically; the
committed suite manifests are what ``World.draw`` gives."""

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from jaxhand.camera import CAMERAS
from jaxhand.synth import motions
from jaxhand.synth.world import World, make_world_recording

ROOT = Path(__file__).resolve().parents[1]


def test_a_seed_draws_the_same_world_and_the_manifest_round_trips():
    a, b = World.draw(7), World.draw(7)
    assert a == b and World.from_dict(json.loads(json.dumps(a.to_dict()))) == a
    assert World.draw(8) != a
    # a last-bit difference between NumPy builds matches; another draw does not
    nudged = dataclasses.replace(a, speed=float(np.nextafter(a.speed, 9.0)))
    assert nudged != a and nudged.matches(a) and not World.draw(8).matches(a)
    with pytest.raises(ValueError):
        World.from_dict({**a.to_dict(), "colour_of_the_sky": "blue"})


def test_drawn_factors_lie_in_their_ranges():
    ws = [World.draw(s) for s in range(150)]
    for w in ws:
        assert w.motion in motions.MOTIONS and w.camera in CAMERAS
        assert 0.5 <= w.speed <= 2.0 and 90 <= w.frames <= 200
        assert w.sensor_model().min_range_mm + 150.0 <= w.distance_mm <= 1300.0
        assert 0 <= w.elevation_deg <= 70 and abs(w.azimuth_deg) <= 70 and abs(w.roll_deg) <= 15
        assert 160.0 <= w.hand["hand_length_mm"] <= 210.0
        assert 20.0 <= w.hand["palm_thickness_mm"] <= 35.0
    # every value of each categorical factor is drawn
    for factor, n in (("camera", 4), ("sensor", 3), ("table", 4), ("sleeve", 3), ("fps", 3)):
        assert len({getattr(w, factor) for w in ws}) == n, factor
    assert {w.hand["surface"] for w in ws} == {"spheremesh", "capsules"}


def test_the_camera_looks_at_the_workspace_from_the_drawn_place():
    w = World.draw(3)
    cam = w.camera_pose()
    target = np.array([-110.0, 250.0, 215.0])
    np.testing.assert_allclose(np.linalg.norm(cam.centre - target), w.distance_mm, rtol=1e-9)
    up = (cam.centre - target)[2] / w.distance_mm
    np.testing.assert_allclose(np.degrees(np.arcsin(up)), w.elevation_deg, atol=1e-6)
    np.testing.assert_allclose(cam.to_camera(target)[:2], 0.0, atol=1e-6)  # on the axis
    np.testing.assert_allclose(cam.R @ cam.R.T, np.eye(3), atol=1e-12)
    # the roll turns the world's up direction in the image by the drawn angle
    up_img = cam.rotate([0.0, 0.0, 1.0])[:2]
    flat = World.from_dict({**w.to_dict(), "roll_deg": 0.0}).camera_pose().rotate([0, 0, 1])[:2]
    turn = np.degrees(np.arctan2(up_img[1], up_img[0]) - np.arctan2(flat[1], flat[0]))
    np.testing.assert_allclose((turn + 180) % 360 - 180, w.roll_deg, atol=1e-6)


def test_a_world_recording_is_deterministic_and_says_its_world(tmp_path):
    w = World.draw(1004)
    a = make_world_recording(w, tmp_path / "a", first=2)
    b = make_world_recording(w, tmp_path / "b", first=2)
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    for f in files:
        assert (a / f).read_bytes() == (b / f).read_bytes(), f
    meta = json.loads((a / "groundtruth" / "meta.json").read_text())
    assert World.from_dict(meta["world"]) == w and meta["fps"] == w.fps
    intr = json.loads((a / "camera.json").read_text())
    assert intr["width"] == w.intrinsics().width


def test_the_committed_suites_are_what_world_draw_gives():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import suites

    for suite, seeds in suites.SEEDS.items():
        ws = suites.worlds(suite)  # raises if a manifest's factors are no longer drawn so
        assert [w.seed for w in ws] == list(seeds)
    assert not set(suites.SEEDS["dev"]) & set(suites.SEEDS["test"])
    assert len(suites.SEEDS["dev"]) >= 12 and len(suites.SEEDS["test"]) >= 30
