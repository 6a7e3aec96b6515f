"""When a hop of a hop-to-rest plan counts: the one judgement of every simulator.

The servo replay (servo_replay.py, no firmware) and the firmware in the loop
(sil.py) both play hop-to-rest plans; each records a :class:`Track` (time,
heel and toe contact, the COG, the whole robot's outline) and the times its
phases switched, and :func:`judge` reads every hop off them, so a hop counts
by the same rule whichever simulator ran it (issue 12's judgement, issue 13
item 3). A hop counts when

- the whole robot (sole, lower leg, upper leg, body) clears the obstacle box
  by ``clearance`` (2 mm) from lift-off to touchdown, the box standing at the
  plan's near edge from the foot where that hop's push-off started;
- the heel at touchdown is past the box's far edge;
- after the touchdown the sole (heel and toe) is never off the floor longer
  than ``contact_gap`` (10 ms);
- the robot is at rest, |v_COG| < ``rest_speed`` (1 cm/s) with heel and toe
  loaded, for the last ``rest_window`` (0.5 s) before the next push-off (the
  last hop: before the time its next push-off would start).

Lift-off is the start of the first loss of contact (heel and toe both off)
after the push-off start that lasts ``min_flight`` (30 ms): a shorter one
lifts the COG by g t^2 / 8 = 1.1 mm at most, so it carries nothing over an
obstacle; it is a sole chattering or skipping at the end of the push-off,
not a flight. Touchdown is the start of the first contact after the
lift-off that lasts ``touchdown_hold`` (2 ms, the firmware's debounce): a
shorter touch is chatter, not a landing. A track that stops before a hop's
end (a fall) is judged on what it holds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from hopbot.model import kinematics as kin
from hopbot.model.robot import Robot
from hopbot.planfile import PlanFile
from hopbot.planner import checks as chk


@dataclass(frozen=True)
class JudgeOptions:
    clearance: float = 0.002        # m, whole robot to the obstacle box
    contact_gap: float = 0.010      # s of lost contact after touchdown that still counts
    rest_window: float = 0.5        # s at rest before the next push-off
    rest_speed: float = 0.01        # m/s of the COG that counts as at rest
    touchdown_hold: float = 0.002   # s a contact must last to be the touchdown
    min_flight: float = 0.030       # s a loss of contact must last to be the lift-off


@dataclass(frozen=True)
class Track:
    """What a simulator recorded, sample by sample (times need not be evenly spaced)."""

    t: np.ndarray                # (n,) s
    heel_down: np.ndarray        # (n,) bool: the heel touches the floor
    toe_down: np.ndarray         # (n,) bool
    foot: np.ndarray             # (n, 2) ankle point F, m: the landing is its x
    heel: np.ndarray             # (n, 2) heel point, m: it must land past the box
    cog: np.ndarray              # (n, 2) m
    cog_v: np.ndarray            # (n, 2) m/s
    # the whole robot's outline: name -> (a, b), each (n, 2), segments a -> b
    segments: Mapping[str, tuple[np.ndarray, np.ndarray]]

    @staticmethod
    def of(robot: Robot, t: np.ndarray, theta: np.ndarray, theta_dot: np.ndarray,
           foot: np.ndarray, foot_v: np.ndarray, foot_angle: np.ndarray,
           heel_down: np.ndarray, toe_down: np.ndarray) -> Track:
        """The track of a recorded robot state: absolute angles and their rates, the
        ankle point and its velocity, the sole's angle from the ground."""
        theta, theta_dot = np.asarray(theta, float), np.asarray(theta_dot, float)
        foot = np.asarray(foot, float)
        cog_v = np.asarray(foot_v, float) + np.einsum(
            "...ij,...j->...i", kin.cog_jacobian(robot, theta), theta_dot)
        segments = chk.body_segments(robot, theta, foot, np.asarray(foot_angle, float))
        return Track(t=np.asarray(t, float), heel_down=np.asarray(heel_down, bool),
                     toe_down=np.asarray(toe_down, bool), foot=foot,
                     heel=segments["sole"][0], cog=foot + kin.cog(robot, theta), cog_v=cog_v,
                     segments=segments)


@dataclass(frozen=True)
class HopResult:
    """One hop as judged; times in s from this hop's push-off start."""

    index: int
    start: float                 # s of the track: the push-off started
    end: float                   # s of the track: the next push-off starts
    liftoff: float
    touchdown: float             # nan: none
    apex: float                  # m: highest COG in flight over the COG at the push-off start
    landing_x: float             # m: ankle x at touchdown from this hop's take-off foot
    clearance: float             # m: least distance of the whole robot to the box
    clearance_part: str          # the segment that came closest
    clearance_time: float
    heel_past: float             # m the landing heel is beyond the far edge (< 0: short)
    contact_gap: float           # s: the longest loss of contact after the touchdown
    rest_time: float             # s at rest when the next push-off starts
    options: JudgeOptions

    @property
    def reasons(self) -> tuple[str, ...]:
        """What made the hop not count, one short name each (empty if it counts)."""
        o = self.options
        if not math.isfinite(self.liftoff):
            return ("no lift-off",)
        out = ["clearance"] if not self.clearance >= o.clearance else []
        if not math.isfinite(self.touchdown):
            return tuple(out) + ("no touchdown",)
        if self.heel_past < 0:
            out.append("heel short")
        if self.contact_gap > o.contact_gap:
            out.append("contact lost")
        if self.rest_time < o.rest_window * (1 - 1e-9):
            out.append("not at rest")
        return tuple(out)

    @property
    def ok(self) -> bool:
        return not self.reasons

    @property
    def why(self) -> str:
        """The reasons with their figures ('' if the hop counts)."""
        o = self.options
        text = {"no lift-off": "no lift-off", "no touchdown": "no touchdown",
                "clearance": f"clearance {self.clearance * 1e3:.1f} mm ({self.clearance_part}) "
                             f"< {o.clearance * 1e3:.1f} mm",
                "heel short": f"heel {-self.heel_past * 1e3:.1f} mm short of the far edge",
                "contact lost": f"contact lost {self.contact_gap * 1e3:.1f} ms after touchdown",
                "not at rest": f"at rest {self.rest_time:.2f} s of the {o.rest_window:.2f} s "
                               "before the next push-off"}
        return ", ".join(text[r] for r in self.reasons)

    def errors(self, planned: Mapping[str, float]) -> dict[str, float]:
        """Run minus plan (:func:`planned_figures`): lift-off, touchdown, apex, landing x."""
        return {"liftoff": self.liftoff - planned["liftoff"],
                "touchdown": self.touchdown - planned["touchdown"],
                "apex": self.apex - planned["apex"],
                "landing_x": self.landing_x - planned["landing_x"]}

    def to_dict(self) -> dict[str, Any]:
        return {"index": self.index, "start": self.start, "end": self.end,
                "liftoff": self.liftoff, "touchdown": self.touchdown, "apex": self.apex,
                "landing_x": self.landing_x, "clearance": self.clearance,
                "clearance_part": self.clearance_part, "clearance_time": self.clearance_time,
                "heel_past": self.heel_past, "contact_gap": self.contact_gap,
                "rest_time": self.rest_time, "ok": self.ok, "reasons": list(self.reasons),
                "why": self.why, "limits": asdict(self.options)}


def describe(hop: HopResult, planned: Mapping[str, float]) -> str:
    """One line: the hop's figures, their errors against the plan's, and its verdict."""
    e = hop.errors(planned)
    parts = [f"{name} {value * 1e3:.1f} {unit} ({e[key] * 1e3:+.1f})"
             for name, key, value, unit in (("lift-off", "liftoff", hop.liftoff, "ms"),
                                             ("touchdown", "touchdown", hop.touchdown, "ms"),
                                             ("apex", "apex", hop.apex, "mm"),
                                             ("landing", "landing_x", hop.landing_x, "mm"))
             if math.isfinite(value)]
    if math.isfinite(hop.clearance):
        parts.append(f"clearance {hop.clearance * 1e3:.1f} mm ({hop.clearance_part})")
    if math.isfinite(hop.touchdown):
        parts += [f"heel {hop.heel_past * 1e3:+.1f} mm past the far edge",
                  f"contact lost {hop.contact_gap * 1e3:.1f} ms at most",
                  f"at rest {hop.rest_time:.2f} s"]
    verdict = f"fails ({hop.why})" if hop.reasons else "counts"
    return f"hop {hop.index + 1}: {', '.join(parts)}: {verdict}"


def consecutive(hops: Sequence[HopResult]) -> int:
    """Hops that count in a row from the first."""
    n = 0
    for h in hops:
        if not h.ok:
            break
        n += 1
    return n


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (exclusive) indices of every run of True in ``mask``."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]


def _run_lengths(t: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Duration of each run: from its first sample to the sample that ends it (to the
    last sample for a run still going at the end)."""
    return t[np.minimum(ends, len(t) - 1)] - t[starts]


def judge(track: Track, starts: Sequence[float], ends: Sequence[float],
          obstacle: chk.Obstacle, options: JudgeOptions = JudgeOptions(),
          ) -> tuple[HopResult, ...]:
    """Every hop of a track: hop k from its push-off start ``starts[k]`` to the next
    push-off start ``ends[k]``; ``obstacle`` stands ``near_edge_x`` from each hop's
    take-off foot. A hop whose push-off start the track does not reach was not made
    and is not judged."""
    out = []
    for k, (t0, t1) in enumerate(zip(starts, ends)):
        i0 = int(np.searchsorted(track.t, t0, "left"))
        i1 = int(np.searchsorted(track.t, t1, "right"))
        if i0 >= len(track.t):
            break                    # the track stopped before this push-off
        out.append(_hop(track, k, i0, max(i1, i0 + 1), float(t0), float(t1), obstacle,
                        options))
    return tuple(out)


def _hop(tr: Track, index: int, i0: int, i1: int, t0: float, t1: float,
         obstacle: chk.Obstacle, o: JudgeOptions) -> HopResult:
    t = tr.t[i0:i1]
    down = tr.heel_down[i0:i1] | tr.toe_down[i0:i1]
    nan = math.nan
    x_start = float(tr.foot[i0, 0])
    box = chk.Obstacle(obstacle.height, obstacle.length, x_start + obstacle.near_edge_x)
    blank = dict(index=index, start=t0, end=t1, touchdown=nan, apex=nan, landing_x=nan,
                 clearance=nan, clearance_part="", clearance_time=nan, heel_past=nan,
                 contact_gap=nan, rest_time=0.0, options=o)
    up_s, up_e = _runs(~down)
    flights = np.nonzero(_run_lengths(t, up_s, up_e) >= o.min_flight * (1 - 1e-9))[0]
    if not flights.size:
        return HopResult(liftoff=nan, **blank)
    lo = int(up_s[flights[0]])
    run_s, run_e = _runs(down[lo:])
    long_enough = _run_lengths(t[lo:], run_s, run_e) >= o.touchdown_hold * (1 - 1e-9)
    # a contact still going when the window ends counts only if it has lasted the hold
    landed = np.nonzero(long_enough)[0]
    td = lo + int(run_s[landed[0]]) if landed.size else len(t) - 1
    flight = slice(i0 + lo, i0 + td + 1)
    gaps = {name: chk.segment_clearance(a[flight], b[flight], box)
            for name, (a, b) in tr.segments.items()}
    part = min(gaps, key=lambda name: float(gaps[name].min()))
    j = int(np.argmin(gaps[part]))
    blank.update(apex=float(tr.cog[flight, 1].max() - tr.cog[i0, 1]),
                 clearance=float(gaps[part][j]), clearance_part=part,
                 clearance_time=float(tr.t[flight][j] - t0))
    if not landed.size:
        return HopResult(liftoff=float(t[lo] - t0), **blank)
    off_s, off_e = _runs(~down[td:])
    gap = float(_run_lengths(t[td:], off_s, off_e).max()) if off_s.size else 0.0
    s = slice(i0 + td, i1)
    still = (tr.heel_down[s] & tr.toe_down[s]
             & (np.hypot(tr.cog_v[s, 0], tr.cog_v[s, 1]) < o.rest_speed))
    rest = 0.0
    if still[-1]:
        first = int(_runs(still)[0][-1])
        rest = float(tr.t[s][-1] - tr.t[s][first])
    blank.update(touchdown=float(t[td] - t0), landing_x=float(tr.foot[i0 + td, 0] - x_start),
                 heel_past=float(tr.heel[i0 + td, 0] - box.far_edge_x), contact_gap=gap,
                 rest_time=rest)
    return HopResult(liftoff=float(t[lo] - t0), **blank)


def planned_figures(plan: PlanFile) -> dict[str, float]:
    """The plan's own lift-off and touchdown (s from the push-off start), apex (the
    predicted flight's highest COG over the stand's, m) and landing x (m): what a
    judged hop is held against (:meth:`HopResult.errors`)."""
    section = plan.extra["hoprest"]
    T = 1.0 / float(section["frame_rate"])
    frames = section["frames"]
    s = plan.samples
    stand = kin.cog(plan.robot, np.array(plan.stand_theta))[1]
    return {"liftoff": (frames["push"] - 1) * T + float(section["liftoff_in_frame"]),
            "touchdown": ((frames["push"] + frames["flight"] - 1) * T
                          + float(section["touchdown_in_frame"])),
            "apex": float(s.cog[s.flight, 1].max() - stand),
            "landing_x": float(section["hop_length"])}
