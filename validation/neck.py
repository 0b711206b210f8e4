"""The bounded neck and the active neck, side by side (issues 18 and 17).

    python -m validation.neck [--data DIR] [--out validation/NECK.md]

Four studies, each labelled fit or prediction where test data are involved:

1. The whole chain's quasi-static moment-angle curve (a pure moment at OC, gravity off, the cadaver set's
   springs: :func:`hn_pin.statics.chain_moment_response`) from -20 to +20 N.m, against the sum of the
   levels' ends of range (the spring file's rom_f, rom_e: their sources say where each comes from) and the
   whole-region flexion-extension range of Vasavada, Li and Delp 1998 (Table 2: skull-C2 40 deg, C2-T1 82
   deg, as the Mortensen 2018 model's README lists them: :data:`VASAVADA_FLEX_EXT_DEG`).
2. Per-level peak angles of the shipped cases (NBDL 15 g with the volunteer set, Stemper 2.6 m/s with the
   cadaver set, as their pipelines run them) beside each level's end of range and anatomical bound
   (hn_pin.simulation.ANATOMICAL_LIMITS_DEG), and whether any run warns of an anatomical bound.
3. Severity: the frontal kind's embedded pulse (hn_pin.pulses.NBDL_DEFAULT) scaled to 8, 12 and 15 g
   (peak and velocity change in proportion), the lumped neck (volunteer.toml) against the muscle neck
   (volunteer_muscles.toml), each with and without its severity law, and the muscle neck with the lumped
   set's proportional law without the EMG floor (a study, `with_lumped_severity_law`): peak head flexion
   relative to T1, and each neck's 1 g brake. No data needed. With data, the same on
   NBDL 15 g's own mean T1 motion (x, z and its pitch, which the embedded pulse lacks) with its excursion
   scaled by 8/15 and 12/15 (hn_pin.motion.BaseMotion.scaled): a stand-in for the lower-severity runs,
   which are not in the data.
4. The muscle neck against the lumped one on the same cases: NBDL 15 g (both identified there: fits) and
   Stemper 2.6 m/s with the cadaver set's ligamentous neck against the same neck with the muscles passive
   (retained muscles: a prediction, the muscles were not identified on it); and the activations of the
   main flexors and extensors on NBDL 15 g.

Without data, studies 1 and 3 run and the others say what they could not do.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from hn_pin import runner
from hn_pin.cases import load_case
from hn_pin.channels import C
from hn_pin.io import data_root, write_text_atomic
from hn_pin.model import load_model
from hn_pin.names import JOINT_LEVEL, NECK_JOINTS
from hn_pin.params import absolute_files, load_toml
from hn_pin.muscles import EMG_ANCHOR, SEVERITY_KEYS
from hn_pin.passive import DEFAULT_CADAVER, DEFAULT_VOLUNTEER, PARAMS_DIR, load_passive
from hn_pin.simulation import ANATOMICAL_LIMITS_DEG

__all__ = ["MUSCLE_SET", "NBDL_G", "SEVERITIES_G", "VASAVADA_FLEX_EXT_DEG", "chain_curve", "level_peaks",
           "main", "severity", "with_passive_muscles"]

NBDL, STEMPER = "nbdl-15g-frontal", "stemper-2004-rear-2.6"
#: The muscle neck's default set (identified by validation.defaults).
MUSCLE_SET = PARAMS_DIR / "volunteer_muscles.toml"
#: Pulse severities of study 3 (g, the sled's nominal peak).
SEVERITIES_G = (8.0, 12.0, 15.0)
#: The sled peak (g) of the NBDL case (its title, "NBDL 15 g frontal volunteer sled tests") and of the frontal
#: kind's embedded pulse, its stand-in (hn_pin.pulses.NBDL_DEFAULT): what study 3 scales from.
NBDL_G = 15.0
#: Whole-region flexion + extension range of motion, skull-T1 (deg): Vasavada A.N., Li S., Delp S.L. (1998),
#: Spine 23:412, Table 2 (skull-C2 40, C2-T1 82), as ../shared/models/mortensen-2018-neck/README.md lists them.
VASAVADA_FLEX_EXT_DEG = 40.0 + 82.0
MOMENTS = np.concatenate([-np.geomspace(20.0, 0.05, 24), [0.0], np.geomspace(0.05, 20.0, 24)])
PLOTS = "plots/neck"


def chain_curve(hn, passive) -> tuple[np.ndarray, np.ndarray]:
    """(moments N.m, head rotation relative to T1 rad) of the whole chain under pure moments at OC."""
    from hn_pin.statics import chain_moment_response
    return MOMENTS, chain_moment_response(hn, passive, MOMENTS)


def level_peaks(hn, data) -> list[dict]:
    """Per shipped case: its per-level peak flexion and extension (deg) and its warnings' anatomical-bound
    lines."""
    out = []
    for case, kind, params in ((NBDL, "frontal", DEFAULT_VOLUNTEER), (STEMPER, "cadaver", DEFAULT_CADAVER)):
        setup = runner.build(load_case(data / case), kind)
        run = runner.simulate(setup, hn)
        q = np.degrees(run.traj.q[:, :len(NECK_JOINTS)])
        out.append({"case": case, "params": params.name, "flex": q.max(0), "ext": q.min(0),
                    "head_t1": np.degrees(run.channels[C["head_t1_angle"]]),
                    "bound_warnings": [w for w in run.warnings if "anatomically impossible" in w]})
    return out


def severity(hn, params: Path, case_dir: Path | None = None) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """(g, t, head rotation relative to T1 rad) of `params` on a frontal T1 motion with its excursion scaled by
    g / NBDL_G for each of SEVERITIES_G (hn_pin.motion.BaseMotion.scaled): the frontal kind's embedded 15 g
    pulse (case_dir None: its peak and velocity change scaled together) or the NBDL case's own T1 motion (the
    frontal pipeline's: the tests' mean)."""
    setup = runner.build(None if case_dir is None else load_case(case_dir), "frontal", params=params)
    base, out, passive = setup.base, [], load_passive(params)
    for g in SEVERITIES_G:
        setup.base = base.scaled(g / NBDL_G)  # and the reflex for its stimulus (a set with reflex_full_at)
        stimulus = setup.settings["reflex_stimulus_m_s2"] * g / NBDL_G
        setup.passive = runner.case_reflex(passive, {**setup.settings, "reflex_stimulus_m_s2": stimulus})
        run = runner.simulate(setup, hn)
        out.append((g, run.t, run.channels[C["head_t1_angle"]]))
    return out


def _edited_copy(params: Path, folder: Path, name: str, edit, note: str) -> Path:
    """A copy of parameter set `params` in `folder`, named `name`, with `edit(doc)` done to its document and
    the files it names made absolute (so the copy loads from wherever it lies); `note` heads it."""
    from hn_pin.identify import dump_toml
    doc = load_toml(params)
    absolute_files(doc, Path(params).parent)
    edit(doc)
    path = folder / name
    path.write_text(dump_toml(doc, f"{Path(params).name} {note}, by validation.neck"))
    return path


def with_passive_muscles(params: Path, folder: Path) -> Path:
    """A copy of cadaver set `params` in `folder` with the muscle set's [muscles] section (the case makes
    them passive for a PMHS: no tone, no reflex; their passive fibre forces act)."""
    def edit(doc):
        doc["muscles"] = load_toml(MUSCLE_SET)["muscles"]
    return _edited_copy(params, folder, "cadaver_passive_muscles.toml", edit,
                        f"with the [muscles] of {MUSCLE_SET.name}")


def without_reflex_scaling(params: Path, folder: Path) -> Path:
    """A copy of volunteer set `params` in `folder` without reflex_full_at ([damping]'s or [muscles']): the
    reflex full at every severity (the seed's law), beside the set's own severity-scaled reflex."""
    def edit(doc):
        doc["damping"].pop("reflex_full_at", None)
        for key in SEVERITY_KEYS:
            doc.get("muscles", {}).pop(key, None)
    return _edited_copy(params, folder, f"{Path(params).stem}_full_reflex.toml", edit, "without reflex_full_at")


def with_lumped_severity_law(params: Path, folder: Path) -> Path:
    """A copy of Hill-muscle set `params` in `folder` with the lumped reflex's proportional severity law:
    [muscles] reflex_full_at = volunteer.toml's [damping] reflex_full_at (NBDL 15 g's stimulus) and no low
    anchor (hn_pin.muscles), a study beside the shipped set, whose ceiling has the EMG floor."""
    full_at = load_toml(DEFAULT_VOLUNTEER)["damping"]["reflex_full_at"]
    def edit(doc):
        for key in SEVERITY_KEYS[1:]:
            doc["muscles"].pop(key, None)
        doc["muscles"]["reflex_full_at"] = {**full_at, "source": f"{DEFAULT_VOLUNTEER.name}'s [damping] reflex_full_at"}
    return _edited_copy(params, folder, f"{Path(params).stem}_scaled_reflex.toml", edit,
                        f"with the [damping] reflex_full_at of {DEFAULT_VOLUNTEER.name}")


def _severity_curves(hn, case_dir: Path | None = None) -> dict:
    """The severity runs of the two necks: the lumped set (its reflex scaled by the stimulus), the same with
    the reflex full at every severity, the Hill-muscle set (its reflex's ceiling with the EMG floor), the same
    with the reflex full at every severity, and with the lumped set's proportional law
    (`with_lumped_severity_law`)."""
    with tempfile.TemporaryDirectory() as tmp:
        return {name: severity(hn, p, case_dir) for name, p in _volunteer_necks(Path(tmp)).items()}


def _volunteer_necks(folder: Path) -> dict:
    """Name -> parameter set of the severity study's five volunteer necks (copies made in `folder`)."""
    return {"lumped (volunteer.toml)": DEFAULT_VOLUNTEER,
            "lumped, reflex full at every severity": without_reflex_scaling(DEFAULT_VOLUNTEER, folder),
            "muscles (volunteer_muscles.toml)": MUSCLE_SET,
            "muscles, reflex full at every severity": without_reflex_scaling(MUSCLE_SET, folder),
            "muscles without the EMG floor (not shipped)": with_lumped_severity_law(MUSCLE_SET, folder)}


def _brake_sentence() -> str:
    """What each volunteer neck does in the 1 g brake of pipelines.rebound alone
    (validation.defaults.brake_flexion_deg), and why the muscles' proportional law is a study."""
    from validation.defaults import brake_flexion_deg
    with tempfile.TemporaryDirectory() as tmp:
        deg = [(name, brake_flexion_deg(p)) for name, p in _volunteer_necks(Path(tmp)).items()]
    return ("volunteer_muscles.toml's reflex has a ceiling, the most excitation it adds above rest: the lumped "
            "set's proportional law up to full at NBDL 15 g's stimulus, never below a floor that grows in proportion "
            f"up to {EMG_ANCHOR[1]:g} at {EMG_ANCHOR[0]:g} m/s^2 and holds it above (neck-muscle EMG of graded "
            "low-speed impacts, Kumar et al. 2004, 2005; [muscles] reflex_full_at, reflex_low_stimulus, "
            "reflex_low_ceiling; `hn_pin.muscles`). The last row has no floor. At 8, 12 and 15 g the proportional "
            "law is above the floor, so the two rows are the same there. Peak head flexion relative to T1 in "
            "`pipelines.rebound`'s 1 g brake alone (its stimulus 3 % of NBDL's): "
            + "; ".join(f"{name} {v:.1f}°" for name, v in deg) + ". Without the floor a 1 g brake meets a "
            "ceiling of 3 % and the head falls forward; the floor's ceiling is never reached in the brake, which "
            "runs as with the full reflex.")


def _severity_rows(curves: dict) -> list[str]:
    """A table row per neck: its peak head flexion relative to T1 (deg) at each severity, and 8 g / 15 g."""
    rows = []
    for name, runs in curves.items():
        pk = [math.degrees(float(np.max(y))) for _, _, y in runs]
        rows.append(f"| {name} | " + " | ".join(f"{v:.1f}" for v in pk) + f" | {pk[0] / pk[-1]:.2f} |")
    return rows


def _score(case_dir: Path, kind: str, params: Path, hn):
    setup = runner.build(load_case(case_dir), kind, params=params)
    run = runner.simulate(setup, hn)
    return runner.score(setup, run, hn)["iso18571_mean"], run


# ------------------------------------------------------------------------------------------------ plots
def _figure(size=(6.4, 4.0), rect=(0.12, 0.13, 0.84, 0.78)):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=size, dpi=90)
    FigureCanvasAgg(fig)
    return fig, fig.add_axes(rect)


def plot_chain(path: Path, m, rot, springs) -> None:
    fig, ax = _figure()
    ax.plot(np.degrees(rot), m, color="tab:red", lw=1.8, label="hn-pin chain (cadaver springs)")
    ax.axvline(np.degrees(np.sum(springs.rom_f)), color="tab:green", ls="--", lw=1, label="sum of the levels' rom_f")
    ax.axvline(-np.degrees(np.sum(springs.rom_e)), color="tab:purple", ls="--", lw=1, label="sum of the levels' rom_e")
    ax.axvspan(-VASAVADA_FLEX_EXT_DEG / 2, VASAVADA_FLEX_EXT_DEG / 2, color="tab:blue", alpha=0.1,
               label=f"Vasavada 1998 flexion+extension {VASAVADA_FLEX_EXT_DEG:g}° (split evenly, for scale)")
    ax.set_xlabel("head rotation relative to T1 (deg, flexion +)")
    ax.set_ylabel("moment at OC (N·m, flexion +)")
    ax.set_title("whole chain, quasi-static pure moment, no gravity", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    fig.savefig(path)


def plot_severity(path: Path, curves: dict, title: str = "embedded frontal pulse scaled to 8, 12, 15 g") -> None:
    """Each neck's head rotation relative to T1 at each severity: a line style per neck, a colour per severity,
    the two keys below the axes."""
    from matplotlib.lines import Line2D
    fig, ax = _figure((6.4, 4.9), (0.12, 0.33, 0.84, 0.61))
    colors = {g: c for g, c in zip(SEVERITIES_G, ("tab:green", "tab:orange", "tab:red"))}
    styles = dict(zip(curves, ("-", ":", "--", "-.", (0, (1, 3))), strict=True))
    for name, runs in curves.items():
        for g, t, y in runs:
            ax.plot(t, np.degrees(y), ls=styles[name], color=colors[g], lw=1.4)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("head rotation rel. T1 (deg, flexion +)")
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    necks = [Line2D([], [], color="k", ls=styles[n], lw=1.4, label=n) for n in curves]
    pulses = [Line2D([], [], color=colors[g], lw=2.5, label=f"{g:g} g") for g in SEVERITIES_G]
    fig.legend(handles=necks, loc="lower left", bbox_to_anchor=(0.02, 0.01), fontsize=7, frameon=False)
    fig.legend(handles=pulses, loc="lower right", bbox_to_anchor=(0.98, 0.05), fontsize=7, frameon=False)
    fig.savefig(path)


# ----------------------------------------------------------------------------------------------- report
def write(out: Path, data: Path | None) -> list[str]:
    hn = load_model()
    cad = load_passive(DEFAULT_CADAVER)
    plots = out.parent / PLOTS
    plots.mkdir(parents=True, exist_ok=True)
    L = ["# The bounded neck and the active neck", "",
         "Generated by `python -m validation.neck` (`make validate`); do not edit by hand. Angles in degrees "
         "(flexion +), moments in N·m.", ""]
    # 1. the chain's moment-angle curve
    m, rot = chain_curve(hn, cad)
    plot_chain(plots / "chain_moment_angle.png", m, rot, cad.springs)
    sf, se = math.degrees(np.sum(cad.springs.rom_f)), math.degrees(np.sum(cad.springs.rom_e))
    L += ["## Whole chain: quasi-static moment–angle curve to ±20 N·m", "",
          "A pure moment at OC, gravity off, the cadaver set's springs (`hn_pin.statics.chain_moment_response`).", "",
          "| moment (N·m) | head rel. T1 (deg) |", "|---|---|"]
    for target in (-20, -10, -5, -2, -1, 1, 2, 5, 10, 20):
        i = int(np.argmin(np.abs(m - target)))
        L.append(f"| {m[i]:+.1f} | {math.degrees(rot[i]):+.1f} |")
    L += ["", f"Sources: the levels' ends of range sum to {sf:.1f}° in flexion and {se:.1f}° in extension "
          f"({sf + se:.0f}° in all; each level's source in the spring file); Vasavada et al. 1998 give "
          f"{VASAVADA_FLEX_EXT_DEG:g}° of flexion + extension for skull–T1 (skull–C2 40°, C2–T1 82°), White and "
          "Panjabi's representative per-level ranges 136° (`hn_pin.simulation.SEGMENT_ROM_DEG`). At 20 N·m the "
          f"chain is at {math.degrees(rot[-1]):+.1f}° and {math.degrees(rot[0]):+.1f}°.", "",
          f"![chain moment-angle]({PLOTS}/chain_moment_angle.png)", ""]
    # 2. per-level peaks
    L += ["## Per-level peak angles of the shipped cases", ""]
    if data is None:
        L += ["Not run: no validation data (--data or HN_PIN_DATA).", ""]
    else:
        peaks = level_peaks(hn, data)
        L += ["| level | end of range flex / ext | anatomical bound | "
              + " | ".join(f"{p['case']} flex / ext" for p in peaks) + " |",
              "|---|---|---|" + "---|" * len(peaks)]
        for j, name in enumerate(NECK_JOINTS):
            lv = JOINT_LEVEL[name]
            L.append(f"| {lv} | {math.degrees(cad.springs.rom_f[j]):.1f} / {math.degrees(cad.springs.rom_e[j]):.1f} | "
                     f"{ANATOMICAL_LIMITS_DEG[lv]:.0f} | "
                     + " | ".join(f"{p['flex'][j]:+.1f} / {p['ext'][j]:+.1f}" for p in peaks) + " |")
        L += ["", "Joint angles are the joint coordinates (from the URDF's zero, which the initial posture is "
              "offset from); the ends of range are the cadaver set's springs (both sets name them). "
              + "; ".join(f"{p['case']} ({p['params']}): head rel. T1 {p['head_t1'].min():+.1f}° to "
                          f"{p['head_t1'].max():+.1f}°, anatomical-bound warnings: {len(p['bound_warnings'])}"
                          for p in peaks) + ".", ""]
    # 3. severity
    curves = _severity_curves(hn)
    plot_severity(plots / "severity.png", curves)
    L += ["## Severity: peak head flexion relative to T1 on the embedded pulse scaled to 8, 12, 15 g", "",
          "No data: the frontal kind's embedded half-sine T1 pulse (`hn_pin.pulses.NBDL_DEFAULT`, 15 g) with its "
          "peak and velocity change scaled together. The NBDL volunteers' peak head flexion relative to T1 "
          "barely changes between 8 and 15 g (issue 17); a model with that signature has a ratio 8 g / 15 g "
          "near 1. volunteer.toml's reflex scales with the stimulus, the pulse's peak T1 acceleration, up to "
          "the full reflex at NBDL 15 g's ([damping] reflex_full_at, `hn_pin.passive.reflex_amplitude`: a "
          "phenomenological law, hn-pin's assumption); the rows \"reflex full at every severity\" are the sets "
          "without their severity law (the seed's law).", "",
          "| neck | " + " | ".join(f"{g:g} g" for g in SEVERITIES_G) + " | 8 g / 15 g |", "|---|" + "---|" * (len(SEVERITIES_G) + 1)]
    L += _severity_rows(curves)
    L += ["", _brake_sentence(), "", f"![severity]({PLOTS}/severity.png)", ""]
    L += ["### The same on NBDL 15 g's own T1 motion, scaled", ""]
    if data is None:
        L += ["Not run: no validation data (--data or HN_PIN_DATA).", ""]
    else:
        on_case = _severity_curves(hn, data / NBDL)
        plot_severity(plots / "severity_nbdl.png", on_case, "NBDL 15 g mean T1 motion, excursion scaled to 8, 12, 15 g")
        L += [f"The frontal pipeline's T1 motion of `{NBDL}` (the tests' mean x, z and pitch: T1 pitches some 20° "
              "forward, which the embedded pulse does not) with its excursion from the initial state scaled by "
              f"g / {NBDL_G:g} (`hn_pin.motion.BaseMotion.scaled`); the {NBDL_G:g} g row is the pipeline's own run. "
              "A stand-in for NBDL's lower-severity runs, which are not in the data: it assumes T1's motion scales "
              "with the sled's pulse.", "",
              "| neck | " + " | ".join(f"{g:g} g" for g in SEVERITIES_G) + " | 8 g / 15 g |",
              "|---|" + "---|" * (len(SEVERITIES_G) + 1)]
        L += _severity_rows(on_case)
        L += ["", f"![severity on NBDL's T1 motion]({PLOTS}/severity_nbdl.png)", ""]
    # 4. muscle against lumped
    L += ["## The muscle neck against the lumped neck", ""]
    if data is None:
        L += ["Not run: no validation data (--data or HN_PIN_DATA).", ""]
        return L
    s_lump, _ = _score(data / NBDL, "frontal", DEFAULT_VOLUNTEER, hn)
    s_mus, run = _score(data / NBDL, "frontal", MUSCLE_SET, hn)
    with tempfile.TemporaryDirectory() as tmp:
        pm = with_passive_muscles(DEFAULT_CADAVER, Path(tmp))
        st_lig, _ = _score(data / STEMPER, "cadaver", DEFAULT_CADAVER, hn)
        st_mus, _ = _score(data / STEMPER, "cadaver", pm, hn)
    L += ["| case | lumped / ligamentous | muscles | label |", "|---|---|---|---|",
          f"| {NBDL} (volunteer) | {s_lump:.3f} (volunteer.toml) | {s_mus:.3f} (volunteer_muscles.toml) | fit "
          "(each identified on it) |",
          f"| {STEMPER} (PMHS) | {st_lig:.3f} (cadaver.toml, no muscles) | {st_mus:.3f} (cadaver.toml + the "
          "muscles, passive) | fit (ligamentous) / prediction (passive muscles: not identified on it) |", "",
          "Leave one volunteer out, both models: validation/CROSSVAL.md.", ""]
    from hn_pin.plots import activation_plot
    from pipelines.common import muscle_activations
    activation_plot(plots / "activations_nbdl.png", run.t, muscle_activations(run),
                    "NBDL 15 g, volunteer_muscles.toml: activations")
    L += [f"![activations]({PLOTS}/activations_nbdl.png)", ""]
    return L


def main(argv=None) -> int:
    from pipelines.common import main_guard
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None, help="folder holding the cases (default: $HN_PIN_DATA)")
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("NECK.md"), help="report file to write")
    args = ap.parse_args(argv)

    def go():
        root = data_root(args.data)
        if root is None:
            print("neck: no validation data (--data or HN_PIN_DATA): the per-level peaks, the severity study on "
                  "NBDL's T1 motion and the muscle-against-lumped scores are not run", file=sys.stderr)
        lines = write(args.out, root)
        write_text_atomic(args.out, "\n".join(lines) + "\n")
        print(f"neck: wrote {args.out}")
        return 0
    return main_guard(go)


if __name__ == "__main__":
    sys.exit(main())
