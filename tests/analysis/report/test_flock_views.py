"""Pictures of big flocks (analysis.report.flock_views): fragments ranked by size, one dot per
drone in its fragment's colour, and the animation's frames."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.colors import to_hex

from analysis.cli import main
from analysis.engine.results import FlockRun
from analysis.report.flock_views import (
    animate_fragments,
    fragment_colours,
    fragment_labels,
    fragment_views_figure,
)
from ephemeral.metrics import flock_radius, min_distance


def _clusters(t: np.ndarray) -> FlockRun:
    """12 drones: clusters of 2 (drones 0-1), 7 (2-8) and 3 (9-11), 1 m apart inside a
    cluster, 50 m between clusters; metric neighbourhood of 1.5 m."""
    x = np.array([0, 1, 100, 101, 102, 103, 104, 105, 106, 50, 51, 52], float)
    pos = np.zeros((1, t.size, 12, 3))
    pos[..., 0] = x
    pos[..., 2] = 4.0
    pos[0, :, :, 1] = t[:, None]  # the flock moves along y
    return FlockRun(times=t, positions=pos, velocities=np.zeros_like(pos),
                    setpoints=np.zeros_like(pos), explored=np.zeros((1, t.size, 12), bool),
                    ready=np.ones((1, t.size, 12), bool), min_distance=min_distance(pos),
                    radius=flock_radius(pos), centroid_error=np.zeros((1, t.size)),
                    targets=np.tile([0.0, 0.0, 3.0], (t.size, 1)), seeds=[1],
                    config={"flock": {"neighbourhood": "metric", "r_h": 1.5}})  # fmt: skip


def test_fragments_are_ranked_largest_first() -> None:
    run = _clusters(np.arange(0.0, 2.01, 0.5))
    ranks = fragment_labels(run, 0, 2)
    np.testing.assert_array_equal(ranks, [2, 2] + [0] * 7 + [1, 1, 1])


def test_the_views_colour_each_drone_by_its_fragment() -> None:
    run = _clusters(np.arange(0.0, 2.01, 0.5))
    fig = fragment_views_figure(run, 0, t=1.0)
    top, side = fig.axes[:2]
    want = fragment_colours(np.array([2, 2] + [0] * 7 + [1, 1, 1]))
    for ax, (a, b) in ((top, (0, 1)), (side, (0, 2))):
        dots = ax.collections[0]
        np.testing.assert_allclose(dots.get_offsets(), run.positions[0, 2][:, [a, b]])
        assert [to_hex(c) for c in dots.get_facecolors()] == [c.lower() for c in want]
    assert "3 fragments" in fig.texts[0].get_text() and "t = 1.0 s" in fig.texts[0].get_text()


def test_the_animation_has_one_frame_per_interval(tmp_path: Path) -> None:
    from PIL import Image

    run = _clusters(np.arange(-1.0, 4.01, 0.25))  # samples from the hover on
    path = animate_fragments(run, 0, tmp_path / "a.gif", every=1.0, fps=5)
    with Image.open(path) as gif:
        assert gif.n_frames == 5  # t = 0, 1, 2, 3, 4 s after the switch
    assert not list(tmp_path.glob(".*"))  # no temporary left behind


def test_simulate_writes_the_animation_on_request(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    args = ["simulate", "--scenario", "aerial-a", "--drones", "3", "--duration", "1",
            "--set", "timing.hover_time=0.5", "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(args) == 0
    assert not (out / "aerial-a_fragments.gif").exists()  # off by default
    assert not (out / "aerial-a_fragments.png").exists()  # a small flock: no fragment views
    assert main([*args, "--animate", "--force"]) == 0
    assert (out / "aerial-a_fragments.gif").stat().st_size > 0
    assert json.loads((out / "summary.json").read_text())["runs"][0]["n_drones"] == 3
