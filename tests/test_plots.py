"""The PNG plots' layout (hn_pin.plots): a title too long for one line is wrapped inside the figure and kept
clear of the axes, on the reused time-plot figure too."""
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from hn_pin import plots

LONG = ("NBDL 15 g frontal volunteer sled tests: head point (+90, +0) mm from the CG: x displacement relative to "
        "T1, T1 frame")


def _inside(fig, ax):
    """The title's extent within the figure's, and its bottom above the axes' top (px)."""
    r = fig.canvas.get_renderer()
    t, a, f = ax.title.get_window_extent(r), ax.get_window_extent(r), fig.bbox
    return t.x0 >= f.x0 and t.x1 <= f.x1 and t.y1 <= f.y1 and t.y0 >= a.y1 - 1e-6


@pytest.mark.parametrize("rect", [plots.TIME_AXES, plots.ACTIVATION_AXES])
def test_a_long_title_is_wrapped_inside_the_figure(rect):
    fig = Figure(figsize=(6.4, 3.8), dpi=plots.DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_axes(rect)
    ax.set_title(LONG, fontsize=10)
    assert not _inside(fig, ax)  # on one line it overflows: the case the wrapping is for
    n = plots.fit_title(ax, LONG)
    assert n >= 2 and ax.title.get_text().count("\n") == n - 1
    assert ax.title.get_text().replace("\n", " ") == LONG  # wrapped at spaces, nothing lost
    assert _inside(fig, ax)
    assert ax.get_position().y1 < rect[1] + rect[3]


def test_a_short_title_keeps_one_line_and_the_axes():
    fig = Figure(figsize=(6.4, 3.8), dpi=plots.DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_axes(plots.TIME_AXES)
    assert plots.fit_title(ax, "head rotation relative to T1 (flexion +)") == 1
    assert np.allclose(ax.get_position().bounds, plots.TIME_AXES)


def test_the_reused_time_figure_restores_its_axes(tmp_path):
    t = np.linspace(0.0, 0.3, 31)
    plots.time_plot(tmp_path / "a.png", LONG, "mm", model=(t, t))
    fig, ax = plots._local.time_fig
    assert _inside(fig, ax)
    plots.time_plot(tmp_path / "b.png", "short", "mm", model=(t, t))
    assert np.allclose(ax.get_position().bounds, plots.TIME_AXES)
    assert (tmp_path / "a.png").stat().st_size > 0 and (tmp_path / "b.png").stat().st_size > 0
