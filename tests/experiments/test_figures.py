"""The costmap figures: one frame named on every axis, lethal in a colour no cost takes, Fig. 5
from a store's maps with both the final model's costmap and the planner's map."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from arte.core.costmap import Costmap
from arte.core.types import GridSpec
from arte.viz.figures import (
    LETHAL_RGBA,
    UNKNOWN_RGBA,
    MapPanel,
    cost_cmap,
    costmap_figure,
    costmap_panels,
    draw_costmap,
    lethal_cmap,
    panels_figure,
)


def _lab(rgb: np.ndarray) -> np.ndarray:
    """sRGB in [0, 1] (..., 3 or 4) -> CIELAB (D65)."""
    rgb = np.asarray(rgb, np.float64)[..., :3]
    lin = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    m = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
    xyz = lin @ m.T / np.array([0.95047, 1.0, 1.08883])
    d = 6 / 29
    f = np.where(xyz > d**3, np.cbrt(xyz), xyz / (3 * d * d) + 4 / 29)
    return np.stack(
        [116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])], -1
    )


def _min_delta_e(colour: tuple[float, ...], cmap_rgba: np.ndarray) -> float:
    return float(np.linalg.norm(_lab(cmap_rgba) - _lab(np.array(colour)), axis=1).min())


def test_lethal_and_unknown_are_far_from_every_cost_colour():
    costs = cost_cmap()(np.linspace(0.0, 1.0, 256))
    # ΔE (CIELAB) to the nearest colour any cost takes: lethal far (the old jet violet sat
    # 20 from jet's own colours), unknown clearly apart, and the two far from each other
    assert _min_delta_e(LETHAL_RGBA, costs) > 50
    assert _min_delta_e(UNKNOWN_RGBA, costs) > 20
    assert _min_delta_e(LETHAL_RGBA, np.array([UNKNOWN_RGBA])) > 50
    # the maps really use them: NaN (unknown) -> grey, the lethal layer -> magenta
    assert np.allclose(cost_cmap()(np.nan), UNKNOWN_RGBA)
    assert np.allclose(lethal_cmap()(1.0), LETHAL_RGBA)
    # perceptually uniform: lightness rises monotonically from 0 to 1
    lightness = _lab(costs)[:, 0]
    assert np.all(np.diff(lightness) > 0)


def _costmap(origin=(-5.0, -5.0)) -> Costmap:
    spec = GridSpec(0.25, (40, 40), origin)
    cost = np.tile(np.linspace(0, 1, 40, dtype=np.float32), (40, 1))
    lethal = np.zeros((40, 40), np.bool_)
    lethal[10:14, 20:24] = True
    unknown = np.zeros((40, 40), np.bool_)
    unknown[30:, :10] = True
    return Costmap(spec, cost, np.zeros_like(cost), lethal, unknown)


def test_draw_costmap_layers_cost_unknown_and_lethal_in_their_cells():
    cm = _costmap()
    fig, ax = plt.subplots()
    try:
        draw_costmap(ax, cm)
        cost_im, lethal_im = ax.get_images()
        cost = np.ma.masked_invalid(cost_im.get_array())
        assert np.array_equal(np.ma.getmaskarray(cost), cm.unknown)
        assert np.allclose(cost.compressed(), cm.cost[~cm.unknown])
        assert np.array_equal(~np.ma.getmaskarray(lethal_im.get_array()), cm.lethal)
        assert np.allclose(lethal_im.get_cmap()(1.0), LETHAL_RGBA)
    finally:
        plt.close(fig)


def test_draw_costmap_through_a_transform_shows_the_world_window():
    cm = _costmap(origin=(0.0, 0.0))  # 10 m square from the odom origin
    fig, ax = plt.subplots()
    try:
        draw_costmap(ax, cm, (20.0, -3.0, math.pi / 2))  # odom -> world: rotate 90°, shift
        # the square's world corners: x in [10, 20], y in [-3, 7]
        assert ax.get_xlim() == pytest.approx((10.0, 20.0))
        assert ax.get_ylim() == pytest.approx((-3.0, 7.0))
    finally:
        plt.close(fig)


def _panel(title: str, to_world) -> MapPanel:
    traj = np.array([[0.0, 0.0], [2.0, 1.0], [4.0, 3.0]])
    return MapPanel(_costmap(), title, traj, traj[[0, -1]], to_world)


def test_world_panels_name_the_world_frame_and_share_one_window(tmp_path: Path):
    panels = [
        _panel("A final", np.array([1.0, 2.0, 0.2])),
        _panel("A planner", np.array([1.0, 2.0, 0.2])),
        _panel("B final", np.array([-3.0, 0.0, -0.4])),
    ]
    fig = panels_figure(panels, "env9 trial 0", ncols=2)
    try:
        axes = [a for a in fig.axes if a.get_title() in {p.title for p in panels}]
        assert len(axes) == 3
        for a in axes:
            assert "world frame" in a.get_xlabel() and "world frame" in a.get_ylabel()
            assert a.get_xlim() == axes[0].get_xlim() and a.get_ylim() == axes[0].get_ylim()
        (legend,) = fig.legends
        labels = {t.get_text() for t in legend.get_texts()}
        assert {"driven", "start", "goal", "unknown", "lethal"} <= labels
        assert "world frame" in fig.get_suptitle()
    finally:
        plt.close(fig)
    out = costmap_panels(panels, tmp_path / "fig.png", "env9 trial 0", ncols=2)
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_panels_without_a_transform_say_odom_and_mixed_frames_are_refused(tmp_path: Path):
    fig = panels_figure([_panel("odom only", None)], "bag")
    try:
        ax = next(a for a in fig.axes if a.get_title() == "odom only")
        assert "odom frame" in ax.get_xlabel() and "odom frame" in fig.get_suptitle()
    finally:
        plt.close(fig)
    with pytest.raises(ValueError, match="to_world"):
        panels_figure([_panel("a", None), _panel("b", np.zeros(3))], "mixed")
    with pytest.raises(ValueError, match="at least one"):
        panels_figure([], "none")
    out = costmap_figure(_costmap(), tmp_path / "one.png", "snapshot")
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_fig5_from_stored_maps_shows_both_costmaps_of_off_and_arte_in_the_world_frame(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    from arte.core.costmap import write_costmaps
    from arte.experiments.table2 import study_specs, write_table2
    from arte.viz import figures
    from tests.experiments.test_table2 import PLACES, _record

    specs = study_specs(1, ["env1"], ["off", "eru"], places=PLACES)
    (tmp_path / "maps").mkdir()
    results = {}
    for s in specs:
        rec = _record(s, 3.0)
        rec["maps"] = f"maps/{s.key()}.npz"
        write_costmaps(
            tmp_path / rec["maps"],
            {"final": _costmap(), "planner": _costmap(origin=(-6.0, -6.0))},
            true_xy=np.array([[10.0, 10.0], [12.0, 11.0]]),
            odom_xy=np.zeros((2, 2)),
            odom_to_world=np.array([10.0, 10.0, 0.1]),
            start_xy=np.array([10.0, 10.0]),
            goal_xy=np.array([14.0, 12.0]),
        )
        results[s.key()] = rec
    seen: list[tuple[list[MapPanel], str]] = []
    real = figures.panels_figure

    def spy(panels, title, ncols=None):
        seen.append((list(panels), title))
        return real(panels, title, ncols)

    monkeypatch.setattr(figures, "panels_figure", spy)
    paths = write_table2(results, tmp_path, specs)
    assert paths["fig5_env1"].read_bytes()[:4] == b"\x89PNG"
    ((panels, title),) = seen
    assert "world frame" in title
    assert len(panels) == 4
    assert sum("planner's map" in p.title for p in panels) == 2
    assert sum("final model" in p.title for p in panels) == 2
    planner = next(p for p in panels if "planner's map" in p.title)
    assert planner.costmap.spec.origin_xy == (-6.0, -6.0)
    assert np.allclose(planner.to_world, (10.0, 10.0, 0.1))
    assert np.allclose(planner.trajectory, [[10.0, 10.0], [12.0, 11.0]])  # world, as stored
    # the simulator's tall rocks of that world, in the world frame, on every panel
    assert planner.obstacles is not None and len(planner.obstacles) > 0
    assert all(p.obstacles is planner.obstacles for p in panels)
    assert "rock" in planner.obstacles_label


def test_navigate_trajectory_png_is_in_the_world_frame_with_the_shared_colours(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    from matplotlib.figure import Figure

    from arte.core.types import ImuBatch, Pose
    from arte.runners.episode import NavigationResult
    from arte.runners.episode_files import write_navigation

    yaw = 0.3
    o2w = Pose((4.0, -2.0, 0.0), (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)))
    imu = ImuBatch(np.zeros(1), np.zeros((1, 3), np.float32), np.zeros((1, 3), np.float32))
    traj = np.array([[4.0, -2.0], [6.0, 0.0], [8.0, 1.0]])
    res = NavigationResult(
        False, "timeout", "timed out", 10.0, 5.0, 3.0, 0, 0, 0, 0, 0, {}, [], {}, {},
        traj, traj - (4.0, -2.0), imu, _costmap(), o2w, {}, (8.0, 1.0), (4.0, -2.0),
    )  # fmt: skip
    seen: list[Figure] = []
    real = Figure.savefig

    def spy(self, *args, **kwargs):
        seen.append(self)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", spy)
    paths = write_navigation(res, tmp_path)
    assert paths["png"].read_bytes()[:4] == b"\x89PNG"
    (fig,) = seen
    ax = fig.axes[0]
    assert "world frame" in ax.get_xlabel() and "world frame" in ax.get_ylabel()
    cost_im, lethal_im = ax.get_images()
    assert np.allclose(cost_im.get_cmap()(np.nan), UNKNOWN_RGBA)
    assert np.allclose(lethal_im.get_cmap()(1.0), LETHAL_RGBA)


def test_the_demos_world_previews_name_the_world_frame(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    from matplotlib.figure import Figure

    from arte.sim import make_world
    from arte.sim.preview import draw_preview

    seen: list[Figure] = []
    real = Figure.savefig

    def spy(self, *args, **kwargs):
        seen.append(self)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", spy)
    out = draw_preview(make_world("env2", "online", 0), tmp_path / "env_online.png")
    assert out.read_bytes()[:4] == b"\x89PNG"
    (fig,) = seen
    maps = [a for a in fig.axes if a.get_xlabel()]  # the two maps (colour bars have none)
    assert len(maps) == 2
    for ax in maps:
        assert "world frame" in ax.get_xlabel() and "world frame" in ax.get_ylabel()
