"""Figures and files of a closed-loop run (`hopbot sil -o DIR`, `hopbot robustness`).

Every time is from the launch (the first frame of the firmware's launch phase,
`sil.launch_time`), as in the text summary.

matplotlib's object API only (Figure + Agg canvas), no pyplot state. The
plan side is the plan executed with ideal servos (simulate.py, from the
launch), shifted to start when the firmware's launch phase starts.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from hopbot.model import joints
from hopbot.model import kinematics as kin
from hopbot.model.robot import JOINTS
from hopbot.sim.sil import SilResult, launch_time, result_to_dict
from hopbot.sim.simulate import Simulation


def _fig(rows: int = 1, cols: int = 1, size: tuple[float, float] = (9, 6)):
    fig = Figure(figsize=size, dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False)
    return fig, axes


def _obstacles(ax, result: SilResult) -> None:
    ob = result.obstacle
    for h in result.hops:
        x0 = h.takeoff_x + ob.near_edge_x
        ax.fill_between([x0, x0 + ob.length], 0, ob.height, color="tab:red", alpha=0.4, lw=0)


def plot_joints(result: SilResult, ideal: Simulation | None, path: Path) -> None:
    s = result.series
    t0 = launch_time(result)
    fig, axes = _fig(3, 1, (9, 8))
    for j, name in enumerate(JOINTS):
        ax = axes[j, 0]
        ax.plot(s.t - t0, s.servo[:, j], label="closed loop (MuJoCo)")
        ax.plot(s.t - t0, s.setpoint[:, j], lw=0.8, label="servo setpoint")
        if ideal is not None:
            th = ideal.series.theta
            sv = joints.servo_angles(th, ideal.series.foot_angle)
            ax.plot(ideal.series.t, sv[:, j], "--", label="plan, ideal servos")
        ax.set_ylabel(f"{name} (rad)")
        ax.set_xlim(-0.2, s.t[-1] - t0)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("time from the launch (s)")
    fig.suptitle("Servo angles: firmware in the loop vs plan")
    fig.savefig(path)


def plot_paths(result: SilResult, ideal: Simulation | None, path: Path) -> None:
    s = result.series
    fig, axes = _fig(2, 1, (9, 7))
    ax = axes[0, 0]
    ax.plot(s.cog[:, 0], s.cog[:, 1], label="COG, loop")
    ax.plot(s.foot[:, 0], s.foot[:, 1], label="ankle F, loop")
    if ideal is not None:
        ax.plot(ideal.series.cog[:, 0], ideal.series.cog[:, 1], "--", label="COG, plan")
        ax.plot(ideal.series.foot[:, 0], ideal.series.foot[:, 1], "--", label="ankle F, plan")
    _obstacles(ax, result)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("height (m)")
    ax.legend(fontsize=8)
    ax = axes[1, 0]
    t0 = launch_time(result)
    ax.plot(s.t - t0, s.foot[:, 1], label="ankle height, loop")
    ax.plot(s.t - t0, s.contact * 0.005, lw=0.8, label="contact (5 mm = on)")
    if ideal is not None:
        ax.plot(ideal.series.t, ideal.series.foot[:, 1], "--", label="ankle height, plan")
    for h in result.hops:
        ax.axvline(h.liftoff_time - t0, color="g", lw=0.6)
        ax.axvline(h.touchdown_time - t0, color="r", lw=0.6)
    ax.set_xlabel("time from the launch (s)")
    ax.set_ylabel("m")
    ax.legend(fontsize=8)
    fig.suptitle("COG and foot: loop vs plan (green lift-off, red touchdown)")
    fig.savefig(path)


def plot_pulses(result: SilResult, path: Path) -> None:
    s = result.series
    t0 = launch_time(result)
    fig, axes = _fig(2, 1, (9, 6))
    for j, name in enumerate(JOINTS):
        axes[0, 0].step(s.frame_t - t0, s.pulses[:, j] / 2.0, where="post", label=name)
    axes[0, 0].set_ylabel("latched pulse (us)")
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].step(s.frame_t - t0, s.phase, where="post")
    axes[1, 0].set_ylabel("firmware phase id")
    axes[1, 0].set_xlabel("time from the launch (s)")
    fig.savefig(path)


def _is_replay(result: SilResult) -> bool:
    """replay records no firmware pulses; sil does."""
    return len(result.series.pulses) == 0


def stick_title(result: SilResult) -> str:
    ob = result.obstacle
    kind = ("replay: plan in MuJoCo, ideal servos" if _is_replay(result)
            else "closed loop: firmware in simavr, MuJoCo robot")
    return (f"{kind}\n{result.requested} hop(s) requested, {len(result.hops)} flight(s); "
            f"obstacle {ob.height * 1e3:.0f} x {ob.length * 1e3:.0f} mm (height x length)")


def stick_animation(result: SilResult, ideal: Simulation | None = None,
                    stride: float = 0.02):
    """The stick-figure animation's figure, its frame function and frame count (in mm).

    The loop's leg is drawn solid with its COG trail; the plan (ideal servos,
    from the launch) faint beside it; each hop's obstacle is a solid box with
    the hop's number and least clearance above it.
    """
    s = result.series
    t_launch = launch_time(result)
    t_first = max(t_launch - 0.1, 0.0)
    times = np.arange(t_first, s.t[-1], stride)
    idx = np.clip(np.searchsorted(s.t, times), 0, len(s.t) - 1)
    fig, axes = _fig(1, 1, (7, 6))
    ax = axes[0, 0]
    ob = result.obstacle
    mm = 1e3
    for h in result.hops:
        x0 = (h.takeoff_x + ob.near_edge_x) * mm
        ax.add_patch(Rectangle((x0, 0.0), ob.length * mm, ob.height * mm, facecolor="tab:red",
                               edgecolor="k", lw=0.8, alpha=1.0, zorder=3,
                               label="obstacle" if h.index == 0 else None))
        ax.text(x0 + ob.length * mm / 2, ob.height * mm + 12 + 55 * (h.index % 2),
                f"hop {h.index + 1}\n{h.min_clearance * mm:+.1f} mm",
                ha="center", va="bottom", fontsize=8, zorder=4,
                color="k" if h.cleared else "tab:red")
    x_lo = float(s.foot[:, 0].min()) - 0.35
    x_hi = float(s.foot[:, 0].max()) + 0.45
    ax.plot([x_lo * mm, x_hi * mm], [0, 0], "k", lw=1)
    ax.set_xlim(x_lo * mm, x_hi * mm)
    top = max(float(kin.joints(result.robot, s.theta[i], s.foot[i])[:, 1].max()) for i in idx)
    ax.set_ylim(-20, top * mm + 60)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("height (mm)")
    ax.set_title(stick_title(result), fontsize=10)
    g_leg = g_sole = None
    if ideal is not None:
        ig = ideal.series
        ax.plot(ig.cog[:, 0] * mm, ig.cog[:, 1] * mm, "--", color="0.6", lw=0.8, alpha=0.6,
                label="COG, plan")
        ax.plot(ig.foot[:, 0] * mm, ig.foot[:, 1] * mm, ":", color="0.6", lw=0.8, alpha=0.6,
                label="ankle, plan")
        (g_leg,) = ax.plot([], [], "o-", lw=3, color="0.6", alpha=0.35, label="leg, plan")
        (g_sole,) = ax.plot([], [], "-", lw=4, color="0.6", alpha=0.35)
    (trail,) = ax.plot([], [], "-", color="tab:red", lw=0.8, label="COG, loop")
    (leg,) = ax.plot([], [], "o-", lw=3, color="tab:blue", label="leg, loop")
    (sole,) = ax.plot([], [], "-", lw=4, color="k")
    (cog,) = ax.plot([], [], "x", color="tab:red", ms=10)
    label = ax.text(0.02, 0.95, "", transform=ax.transAxes, fontsize=9)
    ax.legend(fontsize=7, loc="upper right")

    def draw(k: int):
        i = idx[k]
        pts = kin.joints(result.robot, s.theta[i], s.foot[i])
        leg.set_data(pts[:, 0] * mm, pts[:, 1] * mm)
        ht = kin.sole(result.robot, s.foot[i], s.foot_angle[i])
        sole.set_data(ht[:, 0] * mm, ht[:, 1] * mm)
        cog.set_data([s.cog[i, 0] * mm], [s.cog[i, 1] * mm])
        trail.set_data(s.cog[: i + 1, 0] * mm, s.cog[: i + 1, 1] * mm)
        t = s.t[i] - t_launch
        if ideal is not None:
            ig = ideal.series
            j = int(np.clip(np.searchsorted(ig.t, t), 0, len(ig.t) - 1))
            gp = kin.joints(result.robot, ig.theta[j], ig.foot[j])
            g_leg.set_data(gp[:, 0] * mm, gp[:, 1] * mm)
            gs = kin.sole(result.robot, ig.foot[j], ig.foot_angle[j])
            g_sole.set_data(gs[:, 0] * mm, gs[:, 1] * mm)
        label.set_text(f"t = {t:+.3f} s from the launch" + ("  contact" if s.contact[i] else ""))
        return leg, sole, cog, label

    return fig, draw, len(idx)


def write_gif(result: SilResult, path: Path, ideal: Simulation | None = None, fps: int = 25,
              stride: float = 0.02) -> None:
    """Stick figure of the loop, one frame per ``stride`` seconds of motion."""
    fig, draw, frames = stick_animation(result, ideal, stride)
    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    anim.save(str(path), writer=PillowWriter(fps=fps))


def write_series_csv(result: SilResult, path: Path) -> None:
    s = result.series
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "theta1", "theta2", "theta3", "ankle", "knee", "hip", "set_ankle",
                    "set_knee", "set_hip", "tau_ankle", "tau_knee", "tau_hip", "foot_x",
                    "foot_y", "foot_angle", "cog_x", "cog_y", "contact"])
        for i in range(len(s.t)):
            w.writerow([f"{s.t[i]:.6f}", *(f"{v:.6f}" for v in s.theta[i]),
                        *(f"{v:.6f}" for v in s.servo[i]), *(f"{v:.6f}" for v in s.setpoint[i]),
                        *(f"{v:.5f}" for v in s.torque[i]), f"{s.foot[i, 0]:.6f}",
                        f"{s.foot[i, 1]:.6f}", f"{s.foot_angle[i]:.6f}", f"{s.cog[i, 0]:.6f}",
                        f"{s.cog[i, 1]:.6f}", int(s.contact[i])])


# One-line captions of the closed-loop output folder's files (index.md).
CAPTIONS = {
    "stick.gif": "Stick figure of the run (mm), the plan's leg and paths faint beside it; "
                 "each hop's obstacle solid, with its number and least clearance",
    "joints.png": "Servo angles of the run against their setpoints and the plan, "
                  "time from the launch",
    "paths.png": "COG and ankle paths of the run and the plan, and the ankle height over "
                 "the time from the launch",
    "pulses.png": "Servo pulses the firmware latched and its phase, time from the launch",
    "series.csv": "Every recorded sample of the run (time in s of simulation)",
    "sil.json": "The run's hops and their errors against the plan",
    "replay.json": "The replay's hops and their errors against the plan",
    "robustness.png": "Hops that clear and land (a hop-to-rest plan: that count) per trial "
                      "against the sampled servo speed (colour: foot-switch delay), their "
                      "histogram, and the trials by the reasons their first failing hop fails",
    "robustness.json": "Every trial's sampled errors and its hops",
}


def write_index(out: Path, files: Sequence[Path], title: str, timed: bool = True) -> Path:
    """``index.md`` of an output folder: each file opens with its one-line caption."""
    heading = title.replace("\n", "; ")
    lines = [f"# {heading}", ""]
    if timed:
        lines += ["Times are from the launch (the start of the launch phase).", ""]
    for f in files:
        cap = CAPTIONS.get(f.name, f.name)
        lines.append(f"**{f.name}**: {cap}.")
        lines.append("")
        if f.suffix in (".png", ".gif"):
            lines += [f"![{cap}]({f.name})", ""]
        else:
            lines += [f"[{f.name}]({f.name})", ""]
    path = out / "index.md"
    path.write_text("\n".join(lines))
    return path


def write_outputs(result: SilResult, ideal: Simulation | None, out: str | Path,
                  gif: bool = True) -> list[Path]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = [out / "sil.json", out / "series.csv", out / "joints.png", out / "paths.png",
             out / "pulses.png"]
    (out / "sil.json").write_text(json.dumps(result_to_dict(result), indent=1))
    write_series_csv(result, out / "series.csv")
    plot_joints(result, ideal, out / "joints.png")
    plot_paths(result, ideal, out / "paths.png")
    plot_pulses(result, out / "pulses.png")
    if gif:
        write_gif(result, out / "stick.gif", ideal)
        files.insert(0, out / "stick.gif")
    files.append(write_index(out, files, stick_title(result)))
    return files


def robustness_figure(trials: Sequence[dict[str, Any]],
                      modes: Mapping[str, int] | None = None) -> Figure:
    """Per trial: hops that cleared and landed, against the sampled servo speed factor;
    their histogram; and the failure modes (``Robustness.failure_modes``) when given."""
    fig, axes = _fig(1, 3 if modes is not None else 2, (16 if modes is not None else 11, 4.5))
    speed = np.array([t["servo_speed"] for t in trials], float)
    ok = np.array([t["ok_hops"] for t in trials], float)
    delay = np.array([t["switch_delay"] for t in trials], float) * 1000
    req = max(int(t["requested"]) for t in trials) if trials else 1
    top = max(req, int(ok.max()) if ok.size else 0)
    ax = axes[0, 0]
    sc = ax.scatter(speed, ok, c=delay, cmap="viridis")
    fig.colorbar(sc, ax=ax, label="foot-switch delay (ms)")
    ax.set_xlabel("servo speed factor (x the rated speed)")
    ax.set_ylabel("hops that clear and land (of the trial)")
    # Whole hops from 0 to the requested count, whatever the results (no -0.04..0.04).
    ax.set_ylim(-0.5, top + 0.5)
    ax.set_yticks(np.arange(0, top + 1))
    if speed.size:
        pad = max(0.02, 0.1 * float(np.ptp(speed)))
        ax.set_xlim(float(speed.min()) - pad, float(speed.max()) + pad)
    ax = axes[0, 1]
    ax.hist(ok, bins=np.arange(-0.5, top + 1.5, 1.0), rwidth=0.8)
    ax.set_xticks(np.arange(0, top + 1))
    ax.set_xlim(-0.5, top + 0.5)
    ax.set_xlabel("hops that clear and land, per trial")
    ax.set_ylabel("trials")
    ax.set_ylim(0, max(1, len(trials)) * 1.05)
    if modes is not None:
        ax = axes[0, 2]
        names = list(modes)
        ax.barh(np.arange(len(names)), [modes[n] for n in names])
        ax.set_yticks(np.arange(len(names)), names)
        ax.invert_yaxis()
        ax.set_xlabel("trials (by the reasons of their first hop that fails)")
        ax.set_title("failure modes" if names else "failure modes: none", fontsize=10)
        fig.subplots_adjust(wspace=0.45)    # room for the reasons left of the bars
    every = float(np.mean(ok >= req) * 100) if ok.size else 0.0
    fig.suptitle(f"Robustness: {len(trials)} trial(s) of {req} hop(s) with sampled servo, "
                 f"foot-switch and mass errors; {every:.0f} % make every hop")
    return fig


def plot_robustness(trials: Sequence[dict[str, Any]], path: Path,
                    modes: Mapping[str, int] | None = None) -> None:
    robustness_figure(trials, modes).savefig(path)


def scan_figure(trials: Sequence[dict[str, Any]], name: str, hops: int) -> Figure:
    """A scan (robustness.scan_trials) as a figure: each run's first touchdown tilt
    and least clearance against the scanned parameter, the runs that make every
    hop apart from those that do not, each of those labelled by its first failure."""
    from hopbot.sim.robustness import parameter_unit, parameter_value
    fig, axes = _fig(cols=2, size=(11, 4.5))
    x = np.array([parameter_value(t, name) for t in trials])
    ok = np.array([t["consecutive_ok"] >= hops for t in trials])
    flew = np.array([bool(t.get("touchdown_tilt")) for t in trials])
    panels = (("touchdown_tilt", "first touchdown tilt (mrad, + toe up: heel first)"),
              ("min_clearance", "first hop's least clearance (mm)"))
    good, bad = ok & flew, ~ok & flew
    for ax, (key, label) in zip(axes[0], panels):
        y = np.array([t[key][0] * 1e3 if f else np.nan for t, f in zip(trials, flew)])
        ax.plot(x, y, "-", color="0.7", zorder=1)
        ax.scatter(x[good], y[good], color="tab:green", label="makes every hop", zorder=2)
        ax.scatter(x[bad], y[bad], color="tab:red", marker="x", label="does not", zorder=2)
        for k in np.flatnonzero(bad):
            reasons = next((r for r in trials[k]["reasons"] if r), [])
            if reasons:
                ax.annotate(", ".join(reasons), (x[k], y[k]), textcoords="offset points",
                            xytext=(-4, 6), ha="right", fontsize=7)
        ax.set_xlabel(f"{name} ({parameter_unit(name)}), the others nominal")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{name} across its range: {int(ok.sum())} of {len(trials)} runs make "
                 f"all {hops} hop(s)")
    return fig


def plot_scan(trials: Sequence[dict[str, Any]], name: str, hops: int, path: Path) -> None:
    scan_figure(trials, name, hops).savefig(path)


def plot_servo_scales(rows: Sequence[Mapping[str, Any]], cap: float, path: Path) -> None:
    servo_scales_figure(rows, cap).savefig(path)


def servo_scales_figure(rows: Sequence[Mapping[str, Any]], cap: float) -> Figure:
    """The design table as a figure: the least peak drive against the servo scale,
    the drive cap, and each plan's hops that count in the loop (rows: ``scale``,
    ``drive``, ``hops`` (None: not played), ``of``); with rows that carry
    ``highest`` (m, None: none passes), a second panel of the highest obstacle
    through the loop per scale."""
    climbed = any("highest" in r for r in rows)
    fig, axes = _fig(cols=2 if climbed else 1, size=(11, 4.5) if climbed else (7, 4.5))
    ax = axes[0, 0]
    x = [r["scale"] for r in rows]
    ax.plot(x, [r["drive"] for r in rows], "o-", label="least peak drive (of its own line)")
    ax.axhline(cap, color="tab:red", ls="--", label=f"drive cap {cap:g}")
    for r in rows:
        text = "not played" if r["hops"] is None else f"{r['hops']}/{r['of']} hops"
        ax.annotate(text, (r["scale"], r["drive"]), textcoords="offset points",
                    xytext=(4, 6), fontsize=8)
    ax.set_xlabel("servo scale (x S777 torque, speed and gain), 330 Hz")
    ax.set_ylabel("peak drive / DC line")
    ax.set_title("What a stronger servo buys: the 10 x 10 mm hop to rest")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if climbed:
        ax = axes[0, 1]
        high = [(r.get("highest") or 0.0) * 1e3 for r in rows]
        ax.bar(x, high, width=0.15, color="tab:green")
        for xi, h in zip(x, high):
            ax.annotate(f"{h:g} mm" if h else "none", (xi, h), textcoords="offset points",
                        xytext=(0, 3), ha="center", fontsize=8)
        ax.set_xlabel("servo scale (x S777), 330 Hz")
        ax.set_ylabel("obstacle height (mm)")
        ax.set_title("The highest obstacle through the 5-hop loop")
        ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return fig
