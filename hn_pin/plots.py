"""PNG plots: time histories against test data, and the chain's posture at several instants.

Drawn with matplotlib's object API on the Agg canvas (no pyplot, no global figure state): fixed margins
instead of a tight-layout pass (which renders every figure twice), and one reusable figure per thread
for the time histories, cleared of its artists between plots. Lengths in m, times in s; a time plot's
units are the caller's (its label says which).
"""
from __future__ import annotations

import textwrap
import threading
from pathlib import Path

import numpy as np
import pinocchio as pin
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

__all__ = ["MAIN_EXTENSORS", "MAIN_FLEXORS", "activation_plot", "fit_title", "joint_points", "posture_strip",
           "time_plot"]

DPI = 90
#: zlib level of the PNG files: 1 encodes several times faster than PIL's default 6, for files a few per cent
#: larger (a time plot is ~40 kB either way).
PNG = {"compress_level": 1}
_local = threading.local()
#: Axes of a time plot (figure fractions: left, bottom, width, height) for a one-line title.
TIME_AXES = (0.12, 0.13, 0.85, 0.79)
#: Axes of the activation plot, its key to the right.
ACTIVATION_AXES = (0.12, 0.13, 0.6, 0.79)


def fit_title(ax, title: str, fontsize: float = 10) -> int:
    """Set ax's title, wrapped at spaces onto as few lines as keep it inside its figure (a title is centred
    on its axes; a 100-character channel title overflows a 6.4 in figure), and lower the axes' top by the
    added lines' height so the title stays clear of them. Returns the number of lines."""
    fig = ax.figure
    renderer = fig.canvas.get_renderer()
    box = ax.get_position()
    centre = 0.5 * (box.x0 + box.x1) * fig.bbox.width
    room = 2.0 * min(centre, fig.bbox.width - centre) - 4.0  # px: a title centred on the axes, a margin
    text = ax.set_title(title, fontsize=fontsize)
    width = text.get_window_extent(renderer).width
    chars = len(title)
    while width > room and chars > 10:
        chars = min(chars - 1, int(chars * room / width))
        text.set_text(textwrap.fill(title, chars, break_long_words=False))
        width = text.get_window_extent(renderer).width
    lines = text.get_text().count("\n") + 1
    if lines > 1:  # the added lines' height, in figure fractions
        drop = (lines - 1) * 1.2 * fontsize / 72.0 / fig.get_figheight()
        ax.set_position((box.x0, box.y0, box.width, box.height - drop))
    return lines


def joint_points(hn, q) -> tuple[np.ndarray, np.ndarray]:
    """(x, z) of T1's origin, every joint centre up to OC, and the head CG, relative to T1's origin, ground
    axes, for configuration q (m)."""
    data = hn.data()
    pin.forwardKinematics(hn.model, data, q)
    pin.updateFramePlacements(hn.model, data)
    pts = [data.oMi[hn.model.getJointId("t1_pitch")].translation]
    pts += [data.oMi[j].translation for j in hn.joint_ids.values()]
    pts.append(data.oMf[hn.frames["head_cg"]].translation)
    p = np.array(pts) - pts[0]
    return p[:, 0], p[:, 2]


def posture_strip(path: Path, hn, t, q_full, n: int = 6, title: str = "") -> Path:
    """The chain drawn at n instants spread over the run, side view (x anterior to the right), each
    relative to T1's origin so the neck's motion is seen whatever the sled did. The instants stand side by
    side on one pair of axes at equal scale: instant k is shifted right by k times the strip's spacing
    (the widest posture plus a margin), its T1 origin marked by the tick labelled with its time; a
    0.1 m scale bar gives the lengths."""
    idx = np.linspace(0, len(t) - 1, n).round().astype(int)
    pts = [joint_points(hn, q_full[i]) for i in idx]
    allx = np.concatenate([p[0] for p in pts])
    allz = np.concatenate([p[1] for p in pts])
    pad = 0.09  # m: the head's drawn radius and a margin
    x_lo, x_hi = allx.min() - pad, allx.max() + pad
    step = x_hi - x_lo
    z_lo, z_hi = min(allz.min(), 0) - pad / 3, allz.max() + pad
    W = 2.0 * n  # in; the axes' height follows from equal scale, margins in inches
    ax_w = W - 0.85
    ax_h = ax_w * (z_hi - z_lo) / (n * step)
    H = ax_h + 1.0
    fig = Figure(figsize=(W, H), dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.65 / W, 0.62 / H, ax_w / W, ax_h / H))
    for k, (i, (x, z)) in enumerate(zip(idx, pts)):
        x = x + k * step
        ax.plot(x, z, "-o", color="0.3", ms=3, lw=2)
        ax.add_patch(Circle((x[-1], z[-1]), 0.075, fill=False, color="tab:orange", lw=1.5))
        ax.plot(x[-2], z[-2], "s", color="tab:red", ms=4)  # OC
        if k:
            ax.axvline(x_lo + k * step, color="0.8", lw=0.8)
    x_bar = x_lo + n * step - 0.13  # bottom right of the last instant's cell
    ax.plot([x_bar, x_bar + 0.1], [z_lo + 0.015] * 2, color="k", lw=2)
    ax.text(x_bar + 0.05, z_lo + 0.022, "0.1 m", ha="center", va="bottom", fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlim(x_lo, x_lo + n * step)
    ax.set_ylim(z_lo, z_hi)
    ax.set_xticks(np.arange(n) * step, [f"{1e3 * t[i]:.0f} ms" for i in idx])
    ax.set_xlabel("x - x_T1 (m), each instant shifted right; tick = its T1 origin")
    ax.set_ylabel("z - z_T1 (m)")
    ax.grid(alpha=0.3, axis="y")
    fit_title(ax, title or "posture")
    fig.savefig(path, dpi=DPI, pil_kwargs=PNG)
    return path


def _time_axes():
    """This thread's figure and axes for time plots, emptied of the previous plot's artists."""
    fa = getattr(_local, "time_fig", None)
    if fa is None:
        fig = Figure(figsize=(6.4, 3.8), dpi=DPI)
        FigureCanvasAgg(fig)
        fa = _local.time_fig = (fig, fig.add_axes(TIME_AXES))
    fig, ax = fa
    ax.set_position(TIME_AXES)  # the previous plot's title may have lowered its top
    for a in list(ax.lines) + list(ax.collections) + list(ax.patches) + list(ax.texts):
        a.remove()
    if ax.get_legend() is not None:
        ax.get_legend().remove()
    ax.set_prop_cycle(None)
    ax.relim()
    ax.autoscale(True)
    return fig, ax


def time_plot(path: Path, title: str, ylabel: str, model=None, test=None, corridor=None, band=None,
              extra=()) -> Path:
    """One response: model (t, y), test mean (t, y), its ±1 SD band (t, lo, hi) or corridor (t, y) polygon,
    plus extra (label, t, y) curves. Units are the caller's (the label says which)."""
    fig, ax = _time_axes()
    if corridor is not None:
        ax.fill(corridor[0], corridor[1], color="tab:blue", alpha=0.25, lw=0, label="test corridor")
    if band is not None:
        ax.fill_between(band[0], band[1], band[2], color="tab:blue", alpha=0.25, lw=0, label="test ±1 SD")
    if test is not None:
        ax.plot(test[0], test[1], color="tab:blue", lw=1.5, label="test mean")
    for label, tt, yy in extra:
        ax.plot(tt, yy, lw=1, label=label)
    if model is not None:
        ax.plot(model[0], model[1], color="tab:red", lw=1.8, ls="--", label="hn-pin")
    ax.autoscale_view()
    fit_title(ax, title)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=DPI, pil_kwargs=PNG)
    return path


#: The main flexors and extensors of the sagittal neck (urdf/hn50m_muscles.toml's names): the muscles with the
#: largest flexion or extension moments in the Vasavada/Mortensen model (sternocleidomastoid, longus colli
#: and capitis, anterior scalene; trapezius, splenius and semispinalis capitis, semispinalis cervicis).
MAIN_FLEXORS = ("stern_mast", "long_col_c1thx", "long_cap_sklc4", "scalenus_ant")
MAIN_EXTENSORS = ("trap_acr", "splen_cap_sklthx", "semi_cap_sklthx", "semi_cerv_c3thx")


def activation_plot(path: Path, t, activation: dict, title: str = "") -> Path:
    """Activations (0-1) of the main flexors (solid) and extensors (dashed) against time: `activation` maps a
    muscle's name to its (len(t),) activation; a muscle not in it is left out (a plot with neither is an
    error)."""
    shown = [(n, ls) for names, ls in ((MAIN_FLEXORS, "-"), (MAIN_EXTENSORS, "--")) for n in names if n in activation]
    if not shown:
        raise ValueError("activation_plot: none of the main flexors or extensors is in the run")
    fig = Figure(figsize=(6.4, 3.8), dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_axes(ACTIVATION_AXES)
    for n, ls in shown:
        ax.plot(t, activation[n], ls=ls, lw=1.3, label=("flexor " if ls == "-" else "extensor ") + n)
    ax.set_ylim(0.0, 1.02)
    fit_title(ax, title or "activations of the main flexors and extensors")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("activation (1)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.savefig(path, dpi=DPI, pil_kwargs=PNG)
    return path
