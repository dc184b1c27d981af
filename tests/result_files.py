"""What the tests compare of a result folder: every file but for the timings (quality.csv's
``host_ms`` and ``device_ms``) and run.json (timings, dates), which differ between runs."""

import numpy as np


def result_files(out, *, listing: bool = False) -> dict:
    """A result folder's contents as comparable values; with ``listing`` its file names too."""
    names = ["angles.csv", "keypoints.csv", "arm.csv", "ball.csv", "keypoints.npy"]
    data = {n: (out / n).read_bytes() for n in names}
    z = np.load(out / "parts.npz")
    data |= {f"parts.{k}": z[k].tobytes() for k in z.files}
    q = (out / "quality.csv").read_text().splitlines()
    cols = q[0].split(",")
    keep = [i for i, c in enumerate(cols) if c not in ("host_ms", "device_ms")]
    data["quality"] = [[row.split(",")[i] for i in keep] for row in q]
    if listing:
        data["names"] = sorted(p.name for p in out.iterdir())
    return data
