"""Figures and files of a closed-loop run (`hopbot sil -o DIR`, `hopbot robustness`).

matplotlib's object API only (Figure + Agg canvas), no pyplot state. The
plan side is the plan executed with ideal servos (simulate.py, from the
launch), shifted to start when the firmware's launch phase starts.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from hopbot.model import joints
from hopbot.model import kinematics as kin
from hopbot.model.robot import JOINTS
from hopbot.sim.sil import SilResult, result_to_dict
from hopbot.sim.simulate import Simulation
from hopbot.table import layout as L


def _fig(rows: int = 1, cols: int = 1, size: tuple[float, float] = (9, 6)):
    fig = Figure(figsize=size, dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False)
    return fig, axes


def launch_time(result: SilResult) -> float:
    s = result.series
    idx = np.nonzero(s.phase == L.KIND_LAUNCH)[0]
    return float(s.frame_t[idx[0]]) if idx.size else 0.0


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


def write_gif(result: SilResult, path: Path, fps: int = 25, stride: float = 0.02) -> None:
    """Stick figure of the loop, one frame per ``stride`` seconds of motion."""
    s = result.series
    t0 = max(launch_time(result) - 0.1, 0.0)
    times = np.arange(t0, s.t[-1], stride)
    idx = np.clip(np.searchsorted(s.t, times), 0, len(s.t) - 1)
    fig, axes = _fig(1, 1, (7, 5))
    ax = axes[0, 0]
    _obstacles(ax, result)
    ax.plot([-0.3, 1.0], [0, 0], "k", lw=1)
    x_lo = float(s.foot[:, 0].min()) - 0.35
    x_hi = float(s.foot[:, 0].max()) + 0.45
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(-0.05, 1.0)
    ax.set_aspect("equal")
    (leg,) = ax.plot([], [], "o-", lw=3, color="tab:blue")
    (sole,) = ax.plot([], [], "-", lw=4, color="k")
    (cog,) = ax.plot([], [], "x", color="tab:red", ms=10)
    label = ax.text(0.02, 0.95, "", transform=ax.transAxes)

    def draw(k: int):
        i = idx[k]
        pts = kin.joints(result.robot, s.theta[i], s.foot[i])
        leg.set_data(pts[:, 0], pts[:, 1])
        ht = kin.sole(result.robot, s.foot[i], s.foot_angle[i])
        sole.set_data(ht[:, 0], ht[:, 1])
        cog.set_data([s.cog[i, 0]], [s.cog[i, 1]])
        label.set_text(f"t = {s.t[i]:.3f} s" + ("  contact" if s.contact[i] else ""))
        return leg, sole, cog, label

    anim = FuncAnimation(fig, draw, frames=len(idx), blit=False)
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
        write_gif(result, out / "stick.gif")
        files.append(out / "stick.gif")
    return files


def plot_robustness(trials: Sequence[dict[str, Any]], path: Path) -> None:
    """Per trial: hops that cleared and landed, against the sampled servo speed factor."""
    fig, axes = _fig(1, 2, (11, 4.5))
    speed = np.array([t["servo_speed"] for t in trials])
    ok = np.array([t["ok_hops"] for t in trials])
    delay = np.array([t["switch_delay"] for t in trials]) * 1000
    sc = axes[0, 0].scatter(speed, ok, c=delay, cmap="viridis")
    fig.colorbar(sc, ax=axes[0, 0], label="foot-switch delay (ms)")
    axes[0, 0].set_xlabel("servo speed factor")
    axes[0, 0].set_ylabel("hops that clear and land")
    req = max(int(t["requested"]) for t in trials) if trials else 1
    axes[0, 1].hist(ok, bins=np.arange(-0.5, req + 1.5, 1.0))
    axes[0, 1].set_xlabel("hops that clear and land, per trial")
    axes[0, 1].set_ylabel("trials")
    fig.savefig(path)
