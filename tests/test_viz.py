"""Pictures: the overlay paints the model where it projects, cropped to the hand and scaled up
with a legend, on colour only when it is registered to depth; strips, angle and outlier plots
have their text inside the figure; ``render_results`` writes what it returns.

No tracker runs: poses come from ``hand.forward``, the result folder from ``ResultWriter`` and
the recording is a small ``.npz`` of a plane with a near blob under the hand.
"""

import json

import jax.numpy as jnp
import matplotlib
import numpy as np
import pytest

from jaxhand import hand as H
from jaxhand import viz
from jaxhand.camera import KINECT_V1, Intrinsics, project
from jaxhand.io.frame import Frame

matplotlib.use("Agg")

SHAPE = H.HandShape.default()
SMALL = Intrinsics(width=320, height=240, fx=262.5, fy=262.5, cx=159.5, cy=119.5)
"""A half-size camera: the hand is some 70 px tall in it, as in a real recording."""


def hand_at(k: int = 0, intr: Intrinsics = SMALL):
    """Parts and keypoints of a rest hand moved ``k`` steps sideways, fingers flexed 8k°."""
    pose = H.KinematicPose.rest(wrist=(-30.0 + 6 * k, 60.0, 700.0))
    angles = np.array(pose.angles)
    angles[3:, 0] += np.deg2rad(8.0 * k)  # the fingers' flexion (rows after the thumb)
    pose = H.KinematicPose(pose.wrist, pose.palm_rotation, jnp.asarray(angles, jnp.float32))
    parts = H.forward(pose, SHAPE)
    kp = np.asarray(H.keypoints(parts, SHAPE))
    return np.asarray(parts.centre), np.asarray(parts.rotation), kp, angles


def depth_of(centre, intr: Intrinsics = SMALL) -> np.ndarray:
    """A plane at 1 m with a blob at 700 mm where the palm projects, a few holes."""
    d = np.full(intr.shape, 1000.0, np.float32)
    u, v = project(centre[0], intr)
    yy, xx = np.mgrid[: intr.height, : intr.width]
    d[(xx - u) ** 2 + (yy - v) ** 2 < 35**2] = 700.0
    d[:8, :8] = 0
    return d


def texts_inside(fig) -> None:
    """Every axes' tight box (tick labels, axis labels, title, legend), each y label and the
    suptitle lie inside the figure: nothing is cut off."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox

    def inside(bb, what):
        assert bb.x0 >= box.x0 - 0.5 and bb.y0 >= box.y0 - 0.5, what
        assert bb.x1 <= box.x1 + 0.5 and bb.y1 <= box.y1 + 0.5, what

    for ax in fig.axes:
        inside(ax.get_tightbbox(renderer), f"axes {ax.get_ylabel()!r}")
        inside(ax.yaxis.label.get_window_extent(renderer), ax.get_ylabel())
        inside(ax.xaxis.label.get_window_extent(renderer), ax.get_xlabel())
    if fig._suptitle is not None:
        inside(fig._suptitle.get_window_extent(renderer), fig._suptitle.get_text())


def test_overlay_paints_the_projected_parts(tmp_path):
    parts = H.forward(H.KinematicPose.rest(wrist=(0, 60, 700)), SHAPE)
    img = np.zeros((480, 640, 3), np.uint8)
    out = viz.draw_hand(img, parts.centre, parts.rotation, SHAPE, KINECT_V1)
    painted = out.sum(-1) > 0
    uv = np.round(project(np.asarray(parts.centre), KINECT_V1)).astype(int)
    assert painted[uv[:, 1], uv[:, 0]].all()  # every part centre is painted
    assert painted.mean() < 0.1  # and not the whole image
    viz.save_png(tmp_path / "o.png", out)
    assert (tmp_path / "o.png").stat().st_size > 0


def test_the_crop_holds_the_hand_scaled_up():
    centre, rotation, kp, _ = hand_at(0)
    img = np.zeros((*SMALL.shape, 3), np.uint8)
    x0, y0, x1, y1 = box = viz.hand_box(centre, rotation, SHAPE, SMALL, kp)
    uv = project(kp, SMALL)
    assert (uv[:, 0] >= x0).all() and (uv[:, 0] < x1).all()
    assert (uv[:, 1] >= y0).all() and (uv[:, 1] < y1).all()
    assert 0 <= x0 < x1 <= SMALL.width and 0 <= y0 < y1 <= SMALL.height
    assert (x1 - x0) * (y1 - y0) < 0.5 * SMALL.width * SMALL.height  # a crop, not the image
    out = viz.hand_overlay(img, centre, rotation, SHAPE, SMALL, kp, legend=False)
    assert out.shape[0] == viz.OVERLAY_HEIGHT >= 360 > 2 * (y1 - y0)  # scaled up
    # the keypoints are drawn where they project in the scaled crop
    intr = viz.crop_intrinsics(SMALL, box, out.shape[1], out.shape[0])
    big = np.round(project(kp, intr)).astype(int)
    assert (big >= 0).all() and (big[:, 0] < out.shape[1]).all()
    assert (big[:, 1] < out.shape[0]).all()
    for k, (u, v) in enumerate(big):
        colour = (255, 255, 255) if k == 0 else viz.FINGER_COLOURS[H.FINGERS[(k - 1) // 4]]
        assert tuple(out[v, u]) == colour, k
    # with crop=False the whole image is scaled to the same height
    whole = viz.hand_overlay(img, centre, rotation, SHAPE, SMALL, kp, crop=False, legend=False)
    assert whole.shape[:2] == (viz.OVERLAY_HEIGHT, round(SMALL.width * 400 / SMALL.height))


def test_the_legend_shows_every_part_colour_and_the_label_sits_above():
    centre, rotation, kp, _ = hand_at(0)
    img = np.zeros((*SMALL.shape, 3), np.uint8)
    plain = viz.hand_overlay(img, centre, rotation, SHAPE, SMALL, kp, legend=False)
    full = viz.hand_overlay(img, centre, rotation, SHAPE, SMALL, kp, label="frame 7")
    band = full.shape[0] - plain.shape[0] - viz.legend_bar(plain.shape[1]).shape[0]
    assert band > 10 and full.shape[1] == plain.shape[1]
    np.testing.assert_array_equal(full[band : band + plain.shape[0]], plain)
    legend = full[band + plain.shape[0] :]
    colours = {tuple(c) for c in legend.reshape(-1, 3)}
    for name, colour in viz.FINGER_COLOURS.items():
        assert tuple(colour) in colours, name
    label = full[:band]
    assert (label != viz.BAND).any()  # the label's text is drawn
    assert len(viz.legend_bar(400)) < 30  # one row at an overlay's width


def test_unregistered_colour_falls_back_to_depth():
    centre, rotation, kp, _ = hand_at(0)
    depth = depth_of(centre)
    colour = np.zeros((*SMALL.shape, 3), np.uint8)
    colour[...] = (10, 200, 30)
    image, what = viz.overlay_base(colour, depth)
    assert what == "colour" and image.shape == (*SMALL.shape, 3)
    small = colour[::2, ::2]  # another camera's size: not registered
    image, what = viz.overlay_base(small, depth)
    assert what == "depth (colour not registered)" and image is not None and image.ndim == 2
    assert viz.overlay_base(None, depth)[1] == "depth (no colour)"
    frame = Frame(index=3, timestamp=0.1, depth_mm=depth, color=small)
    got = viz.frame_overlay(frame, centre, rotation, SHAPE, SMALL, kp)
    want = viz.hand_overlay(depth, centre, rotation, SHAPE, SMALL, kp,
                            label="frame 3  0.10 s  on depth (colour not registered)")  # fmt: skip
    np.testing.assert_array_equal(got, want)
    assert not (got == (10, 200, 30)).all(-1).any()  # none of the colour image shows
    on_colour = viz.frame_overlay(Frame(3, 0.1, depth, colour), centre, rotation, SHAPE, SMALL)
    assert (on_colour == (10, 200, 30)).all(-1).mean() > 0.3  # around the hand: the colour


@pytest.mark.parametrize("k", [1, 4, 6])
def test_the_strip_has_k_panels(k):
    rng = np.random.default_rng(k)
    panels = [np.full((100 + 10 * (i % 2), 80 + i, 3), rng.integers(60, 250, 3), np.uint8)
              for i in range(k)]  # fmt: skip
    strip = viz.overlay_strip(panels, title="trial 1", gap=6)
    widths = sum(p.shape[1] for p in panels) + 6 * (k - 1)
    assert strip.shape[1] == widths
    legend = viz.legend_bar(widths).shape[0]
    title = strip.shape[0] - legend - 110
    body = strip[title : title + 100]  # the panels' common rows
    gap = (body == viz.BAND).all(axis=(0, 2))
    runs = np.diff(np.concatenate([[0], gap.astype(int), [0]]))
    assert (runs == 1).sum() == k - 1  # K panels, K - 1 gaps between them
    with pytest.raises(ValueError):
        viz.overlay_strip([])


def test_angle_plot_in_degrees_with_lost_frames_shaded_and_text_inside(tmp_path):
    import matplotlib.pyplot as plt

    t = np.arange(40) / 30.0
    angles = {c: np.full(40, 0.1) for c in H.ANGLE_COLUMNS}
    angles["index_pip_flexion"] = np.linspace(0, np.pi / 2, 40)
    angles["elbow_flexion"] = np.full(40, np.nan)  # no arm: no elbow panel
    lost = np.zeros(40, bool)
    lost[10:14] = lost[30:33] = True
    fig = viz.plot_angles(t, angles, lost=lost, title="subject 3 / trial 2")
    assert len(fig.axes) == 5  # one panel per finger
    index = fig.axes[1]
    assert index.get_ylabel() == "index (°)" and fig.axes[-1].get_xlabel() == "time (s)"
    pip = next(line for line in index.get_lines() if line.get_label() == "PIP")
    np.testing.assert_allclose(pip.get_ydata()[[0, -1]], [0.0, 90.0])  # degrees
    assert [t.get_text() for t in fig.axes[0].get_legend().get_texts()] == [
        "CMC", "MCP", "IP", "lost"]  # fmt: skip
    assert len(index.patches) == 2  # two runs of lost frames
    assert "subject 3 / trial 2" in fig._suptitle.get_text()
    texts_inside(fig)
    plt.close(fig)
    fig = viz.plot_angles(t, angles | {"elbow_flexion": np.full(40, 0.5)}, path=tmp_path / "a.png")
    assert len(fig.axes) == 6 and (tmp_path / "a.png").stat().st_size > 0
    texts_inside(fig)


def test_outlier_plot_labels_fit_and_name_the_result(tmp_path):
    import matplotlib.pyplot as plt

    lost = np.zeros(50, bool)
    lost[20:25] = True
    fig = viz.plot_quality(np.arange(50), np.linspace(0, 0.6, 50), title="p01/reach", lost=lost)
    ax = fig.axes[0]
    assert ax.get_ylabel() == "outliers (> 5 mm)"
    assert "p01/reach" in ax.get_title() and "Fig" not in ax.get_title()
    texts_inside(fig)
    plt.close(fig)
    viz.plot_quality(np.arange(10), np.linspace(0, 0.5, 10), path=tmp_path / "q.png")
    assert (tmp_path / "q.png").stat().st_size > 0


def test_plot_3d_writes_a_file(tmp_path):
    import matplotlib.pyplot as plt

    parts = H.forward(H.KinematicPose.rest(), SHAPE)
    fig = plt.figure()
    viz.plot_3d(fig.add_subplot(projection="3d"), parts.centre, parts.rotation, SHAPE,
                points=np.random.default_rng(0).normal(size=(100, 3)))  # fmt: skip
    fig.savefig(tmp_path / "3d.png")
    plt.close(fig)
    assert (tmp_path / "3d.png").stat().st_size > 0


# ------------------------------------------------------------------------------ render_results

N_FRAMES = 9
LOST = (5, 6)


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    """A recording of N_FRAMES frames (``.npz``, registered colour) and a result folder of it
    written by ResultWriter from known poses; frames LOST flagged lost."""
    from jaxhand.io.writer import write_npz
    from jaxhand.results import ResultWriter
    from jaxhand.run import QUALITY_FILE_COLUMNS

    root = tmp_path_factory.mktemp("viz")
    hands = [hand_at(k) for k in range(N_FRAMES)]
    frames = []
    for k, (centre, *_) in enumerate(hands):
        colour = np.zeros((*SMALL.shape, 3), np.uint8)
        colour[..., 1] = 120
        colour[depth_of(centre) < 800] = (200, 160, 140)
        frames.append(Frame(index=k, timestamp=k / 30, depth_mm=depth_of(centre), color=colour))
    rec = write_npz(root / "rec.npz", frames, SMALL)
    out = root / "p01" / "reach"
    run = {"recording": str(rec), "camera": SMALL.to_dict(), "fps": 30.0,
           "handedness": "right",
           "shape": SHAPE.to_dict()}  # fmt: skip
    with ResultWriter(out, N_FRAMES, quality_columns=QUALITY_FILE_COLUMNS, run=run) as w:
        for k, (centre, rotation, kp, angles) in enumerate(hands):
            quality = {c: 0 for c in QUALITY_FILE_COLUMNS} | {
                "outlier_share": 0.1 + 0.05 * k,
                "lost": int(k in LOST),
                "frame_flags": "",
            }
            w.write(k, k, k / 30, centre=centre, rotation=rotation, keypoints=kp,
                    angles=angles.reshape(45), arm=np.full((3, 3), np.nan),
                    quality=quality)  # fmt: skip
    assert json.loads((out / "run.json").read_text())["frames_done"] == N_FRAMES
    return out


def test_render_results_writes_what_it_returns(result):
    from jaxhand.run import render_results

    stale = result / "render" / "overlay_000099.png"
    stale.parent.mkdir(exist_ok=True)
    stale.write_bytes(b"stale")
    written = render_results(result, every=4, view3d_every=8, progress=False)
    render = result / "render"
    assert set(written) >= {"overlay", "view3d", "outlier_share", "video", "strip", "angles"}
    assert written["video"] is None and not stale.exists()
    assert [p.rsplit("/", 1)[1] for p in written["view3d"]] == [
        "view3d_000000.png", "view3d_000008.png"]  # fmt: skip
    assert [p.rsplit("/", 1)[1] for p in written["overlay"]] == [
        "overlay_000000.png", "overlay_000004.png", "overlay_000008.png"]  # fmt: skip
    files = {str(render / p.name) for p in render.iterdir()}
    assert files == {*written["overlay"], *written["view3d"], written["strip"],
                     written["angles"], written["outlier_share"]}  # fmt: skip
    assert {p.name for p in render.iterdir()} >= {"overlay_strip.png", "angles.png",
                                                  "outlier_share.png"}  # fmt: skip
    import cv2

    overlay = cv2.imread(written["overlay"][0])
    assert overlay.shape[0] > viz.OVERLAY_HEIGHT >= 360  # scaled-up crop, label and legend
    assert overlay.shape[1] < SMALL.width * viz.OVERLAY_HEIGHT / SMALL.height  # cropped
    strip = cv2.imread(written["strip"])[..., ::-1]
    assert strip.shape[1] > 5 * strip.shape[0] / 2  # six panels side by side
    gap = (strip[strip.shape[0] // 2 - 50 : strip.shape[0] // 2 + 50] == viz.BAND).all(axis=(0, 2))
    assert (np.diff(np.concatenate([[0], gap.astype(int), [0]])) == 1).sum() == 5


def test_render_only_the_strip_and_plots(result):
    from jaxhand.run import render_results

    render_results(result, every=1, view3d_every=0, progress=False)
    written = render_results(result, overlays=False, view3d_every=0, strip=3, progress=False)
    assert written["overlay"] == [] and written["view3d"] == []
    names = sorted(p.name for p in (result / "render").iterdir())
    assert names == ["angles.png", "outlier_share.png", "overlay_strip.png"]
