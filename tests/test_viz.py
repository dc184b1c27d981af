"""Pictures: the overlay paints the model where it projects, plots write files."""

import matplotlib
import numpy as np

from jaxhand import hand as H
from jaxhand import viz
from jaxhand.camera import KINECT_V1, project

matplotlib.use("Agg")


def test_overlay_paints_the_projected_parts(tmp_path):
    shape = H.HandShape.default()
    parts = H.forward(H.KinematicPose.rest(wrist=(0, 60, 700)), shape)
    img = np.zeros((480, 640, 3), np.uint8)
    out = viz.draw_hand(img, parts.centre, parts.rotation, shape, KINECT_V1)
    painted = out.sum(-1) > 0
    uv = np.round(project(np.asarray(parts.centre), KINECT_V1)).astype(int)
    assert painted[uv[:, 1], uv[:, 0]].all()  # every part centre is painted
    assert painted.mean() < 0.1  # and not the whole image
    viz.save_png(tmp_path / "o.png", out)
    assert (tmp_path / "o.png").stat().st_size > 0


def test_depth_picture_marks_holes_blue():
    d = np.full((4, 4), 1000.0)
    d[0, 0] = 0
    rgb = viz.depth_to_rgb(d)
    assert tuple(rgb[0, 0]) == (0, 0, 160) and rgb.shape == (4, 4, 3)


def test_plots_write_files(tmp_path):
    import matplotlib.pyplot as plt

    viz.plot_quality(np.arange(10), np.linspace(0, 0.5, 10), path=tmp_path / "q.png")
    assert (tmp_path / "q.png").exists()
    shape = H.HandShape.default()
    parts = H.forward(H.KinematicPose.rest(), shape)
    fig = plt.figure()
    viz.plot_3d(fig.add_subplot(projection="3d"), parts.centre, parts.rotation, shape,
                points=np.random.default_rng(0).normal(size=(100, 3)))  # fmt: skip
    fig.savefig(tmp_path / "3d.png")
    plt.close(fig)
    assert (tmp_path / "3d.png").stat().st_size > 0
