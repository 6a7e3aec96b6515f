"""Monte Carlo of the closed loop: the robot, servos and switch are not the plan's.

Each trial draws, in the robot's spread (model/spread.py), independently:
every segment mass and inertia within +-``mass`` / +-``inertia`` (the plan
keeps the nominal values), and for the servos (all three the same type, so
one draw for all; issue 13's ranges) the position gain within +-``gain``,
the deadband in ``deadband_us``, the speed within +-``speed``, the reflected
rotor inertia in ``rotor_inertia`` (log-uniform: the estimate spans a decade
around its ~1e-2 kg m^2 centre) and the gear friction in ``friction``; a
foot-switch delay in [0, ``max_delay``]; and the soft contact's time
constant (MuJoCo's solref[0], how fast the floor pushes a penetration back)
in ``contact_time``, log-uniform like the rotor inertia: it spans a decade
(2-20 ms, issue 13), over which a stiffness-like parameter matters by its
ratio, so each factor of it gets the same share of trials (uniform would put
three quarters of them above 6 ms). All uniform but the rotor inertia and
the contact time. The contact time is drawn from a stream of its own (seed,
1), so that a seed draws the other values it drew before the contact time
was added. The servo is the plan robot's with these values
(``Perturbation.servo``): the speed scales the no-load speed and, through
the back-EMF damping stall / no-load, the speed the law reaches at full
drive.

A measured robot (``measured``, `hopbot robustness --spread F --measured
NAMES`) is the same draws with the named parameters pulled toward the
nominal robot to F of their distance: what is left of the spread once those
are measured, the rest unknown as before.

A scan (``scan_trials``, `hopbot robustness --scan NAME`) steps one parameter
across its range with the others nominal; each trial records its hops'
touchdown tilt (the sole's angle to the floor, + toe up) and landing, which
show on which side of that parameter the plan stops hopping and why.

A steady-cycle plan's hop counts when it clears the obstacle and lands
(sil.py); a hop-to-rest plan's by the one hop-to-rest judgement (judge.py),
each trial recording why each hop failed; the report counts the trials by
the reasons of their first hop that does not count (``failure_modes``).
Trials run in separate processes (each has its own
simavr and MuJoCo instance). Ctrl-C (KeyboardInterrupt) in the parent
stops the run: the trials already finished are kept
(``Robustness.interrupted``), the ones not started are cancelled.
"""

from __future__ import annotations

import signal
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

from hopbot.model.servo import Servo
from hopbot.model.spread import SEGMENT_PARAMETERS, Perturbation, Spread
from hopbot.planfile import PlanFile
from hopbot.sim.sil import FirmwareFiles, SilOptions, run_sil


@dataclass(frozen=True)
class Trial:
    index: int
    mass_scale: tuple[float, float, float]
    inertia_scale: tuple[float, float, float]
    servo_gain: float            # x the servo's kp
    deadband_us: float
    servo_speed: float           # x the servo's no-load speed
    rotor_inertia: float         # kg m^2
    friction: float              # N m
    switch_delay: float
    contact_time: float          # s: the soft contact's time constant (solref[0])


def draw_trials(n: int, seed: int = 0, spread: Spread = Spread()) -> list[Trial]:
    rng = np.random.default_rng(seed)
    contact = np.exp(np.random.default_rng((seed, 1)).uniform(*np.log(spread.contact_time), n))
    out = []
    for i in range(n):
        out.append(Trial(
            index=i,
            mass_scale=tuple(float(v) for v in rng.uniform(1 - spread.mass, 1 + spread.mass, 3)),
            inertia_scale=tuple(float(v) for v in
                                rng.uniform(1 - spread.inertia, 1 + spread.inertia, 3)),
            servo_gain=float(rng.uniform(1 - spread.gain, 1 + spread.gain)),
            deadband_us=float(rng.uniform(*spread.deadband_us)),
            servo_speed=float(rng.uniform(1 - spread.speed, 1 + spread.speed)),
            rotor_inertia=float(np.exp(rng.uniform(*np.log(spread.rotor_inertia)))),
            friction=float(rng.uniform(*spread.friction)),
            switch_delay=float(rng.uniform(0.0, spread.max_delay)),
            contact_time=float(contact[i])))
    return out  # type: ignore[return-value]


END_PARAMETERS = ("mass", "inertia", "gain", "deadband", "speed", "rotor inertia",
                  "friction", "switch delay", "contact time")


def field_range(field: str, spread: Spread) -> tuple[float, float]:
    """A Trial field's range in ``spread``: a factor's about 1, the others' own."""
    factor = {"mass_scale": spread.mass, "inertia_scale": spread.inertia,
              "servo_gain": spread.gain, "servo_speed": spread.speed}
    if field in factor:
        return 1 - factor[field], 1 + factor[field]
    return {"deadband_us": spread.deadband_us, "rotor_inertia": spread.rotor_inertia,
            "friction": spread.friction, "switch_delay": (0.0, spread.max_delay),
            "contact_time": spread.contact_time}[field]


# Each END_PARAMETERS name's Trial field (the masses and inertias all segments at once).
END_FIELDS = {"mass": "mass_scale", "inertia": "inertia_scale", "gain": "servo_gain",
              "deadband": "deadband_us", "speed": "servo_speed",
              "rotor inertia": "rotor_inertia", "friction": "friction",
              "switch delay": "switch_delay", "contact time": "contact_time"}


def end_trials(servo: Servo, spread: Spread = Spread(),
               contact_time: float = 0.002) -> list[tuple[str, Trial]]:
    """The robot's spread one parameter at a time: the nominal robot, then each
    parameter of END_PARAMETERS at the low and the high end of its range with
    every other at its nominal value (the servo's own; switch delay 0, the
    contact time constant ``contact_time``, the loop's default). Labelled."""
    nominal = nominal_trial(servo, contact_time)
    out = [("nominal", nominal)]
    for name in END_PARAMETERS:
        field = END_FIELDS[name]
        for end, value in zip(("low", "high"), field_range(field, spread)):
            if field in ("mass_scale", "inertia_scale"):
                value = (value,) * 3
            if value != getattr(nominal, field):    # an end at the nominal value: run once
                out.append((f"{name} {end}",
                            replace(nominal, index=len(out), **{field: value})))
    return out


def scan_trials(name: str, servo: Servo, spread: Spread = Spread(), points: int = 9,
                contact_time: float = 0.002) -> list[tuple[str, Trial]]:
    """One parameter of PARAMETERS stepped evenly across its range in ``points``
    runs (in log where it is drawn in log), every other at its nominal value
    (:func:`nominal_trial`): where along that one uncertainty the plan stops
    hopping, and on which side. Labelled by the value."""
    if points < 2:
        raise ValueError(f"--points: a scan needs at least 2 points, got {points}")
    field, seg, log = next((f, s, g) for n, f, s, g in PARAMETERS if n == name)
    lo, hi = field_range(field, spread)
    values = (np.exp(np.linspace(np.log(lo), np.log(hi), points)) if log
              else np.linspace(lo, hi, points))
    nominal = nominal_trial(servo, contact_time)
    out = []
    for i, v in enumerate(float(x) for x in values):
        if seg is None:
            change, text = v, f"{name} {v:.4g}"
        else:
            change = tuple(v if k == seg else 1.0 for k in range(3))
            text = f"{name} x{v:.3f}"
        out.append((text, replace(nominal, index=i, **{field: change})))
    return out


def trial_servo(servo: Servo, trial: Trial) -> Servo:
    """The servo of one trial: ``servo`` with the drawn gain, deadband, speed, rotor
    inertia and friction (the back-EMF damping follows the speed, stall / no-load)."""
    return Perturbation(servo_gain=trial.servo_gain, servo_speed=trial.servo_speed,
                        deadband_us=trial.deadband_us, rotor_inertia=trial.rotor_inertia,
                        friction=trial.friction).servo(servo)


def trial_options(plan: PlanFile, trial: Trial, hops: int,
                  base: SilOptions = SilOptions()) -> SilOptions:
    """The loop's options of one trial: ``base`` with the trial's servo, masses,
    inertias, switch delay and contact time constant (its damping ratio kept)."""
    return replace(base, hops=hops, servo=trial_servo(base.servo or plan.robot.servo, trial),
                   mass_scale=trial.mass_scale, inertia_scale=trial.inertia_scale,
                   switch_delay=trial.switch_delay,
                   model=replace(base.model, solref=(trial.contact_time, base.model.solref[1])))


def run_trial(plan: PlanFile, fw: FirmwareFiles, trial: Trial, hops: int,
              base: SilOptions = SilOptions()) -> dict[str, Any]:
    r = run_sil(plan, fw, trial_options(plan, trial, hops, base))
    # the sole's angle to the floor as each hop touches down (+ toe up, heel first)
    s = r.series
    tilts = [float(np.interp(h.touchdown_time, s.t, s.foot_angle)) for h in r.hops[:hops]]
    out = dict(asdict(trial), requested=hops, consecutive_ok=r.consecutive_ok(), fell=r.fell,
               realtime_factor=r.realtime_factor, touchdown_tilt=tilts,
               landing_x=[h.landing_x for h in r.hops[:hops]])
    if r.judged is not None:
        judged = r.judged[:hops]
        # hops the run never started (it fell, or a flight never landed) do not count
        why = [h.why for h in judged] + ["not made"] * (hops - len(judged))
        reasons = [list(h.reasons) for h in judged] + [["not made"]] * (hops - len(judged))
        return dict(out, ok_hops=sum(h.ok for h in judged), why=why, reasons=reasons,
                    min_clearance=[h.clearance for h in judged])
    first = r.hops[:hops]
    good = [bool(h.cleared and h.landed) for h in first]
    reasons = [[name for name, bad in (("hits the obstacle", not h.cleared),
                                       ("does not land", not h.landed)) if bad]
               for h in first] + [["not made"]] * (hops - len(first))
    return dict(out, ok_hops=int(sum(good)), cleared=[h.cleared for h in first],
                landed=[h.landed for h in first], reasons=reasons,
                why=[", ".join(rs) for rs in reasons],
                min_clearance=[h.min_clearance for h in first])


@dataclass(frozen=True)
class Robustness:
    trials: tuple[dict[str, Any], ...]      # the finished trials, in index order
    hops: int
    interrupted: bool = False               # Ctrl-C stopped the run before every trial

    @property
    def share(self) -> float:
        """Share of all requested hops that cleared the obstacle and landed."""
        total = self.hops * len(self.trials)
        return sum(t["ok_hops"] for t in self.trials) / total if total else 0.0

    @property
    def all_ok_share(self) -> float:
        return (sum(t["consecutive_ok"] >= self.hops for t in self.trials) / len(self.trials)
                if self.trials else 0.0)

    @property
    def failure_modes(self) -> dict[str, int]:
        """Trials that did not make every hop, counted by each reason of their first hop
        that does not count (a hop may fail for several), most frequent first."""
        counts: Counter[str] = Counter()
        for t in self.trials:
            failed = [r for r in t["reasons"] if r]
            if t["consecutive_ok"] < self.hops and failed:
                counts.update(failed[0])
        return dict(counts.most_common())


# Each drawn parameter by name: the Trial field, the segment (masses and inertias)
# and whether it is drawn in log (its range spans a decade). The clearance fit and
# --measured name the parameters from here.
PARAMETERS = tuple((name, "mass_scale" if k < 3 else "inertia_scale", k % 3, False)
                   for k, name in enumerate(SEGMENT_PARAMETERS)) + (
    ("servo gain", "servo_gain", None, False), ("deadband", "deadband_us", None, False),
    ("servo speed", "servo_speed", None, False), ("rotor inertia", "rotor_inertia", None, True),
    ("gear friction", "friction", None, False), ("switch delay", "switch_delay", None, False),
    ("contact time", "contact_time", None, True))
# What a builder measures together: weighs the segments, swings them, bench-tests a servo.
GROUPS = {"masses": SEGMENT_PARAMETERS[:3], "inertias": SEGMENT_PARAMETERS[3:],
          "servo": ("servo gain", "deadband", "servo speed", "rotor inertia", "gear friction")}


def _value(trial: dict[str, Any], field: str, segment: int | None, log: bool) -> float:
    v = trial[field] if segment is None else trial[field][segment]
    return float(np.log(v)) if log else float(v)


# The unit of each Trial field that is not a factor of the nominal robot's value.
UNITS = {"deadband_us": "us", "rotor_inertia": "kg m^2", "friction": "N m",
         "switch_delay": "s", "contact_time": "s"}


def parameter_unit(name: str) -> str:
    return UNITS.get(next(f for n, f, _, _ in PARAMETERS if n == name), "x nominal")


def parameter_value(trial: dict[str, Any], name: str) -> float:
    """A trial's value of the parameter ``name`` of PARAMETERS, as drawn (not in log)."""
    field, seg = next((f, s) for n, f, s, _ in PARAMETERS if n == name)
    return _value(trial, field, seg, False)


DRAWN = tuple((name, lambda t, f=field, s=seg, g=log: _value(t, f, s, g))
              for name, field, seg, log in PARAMETERS)


def parameter_names(text: str, option: str = "--measured") -> tuple[str, ...]:
    """The parameters a comma list names: PARAMETERS' names (hyphens or underscores
    for the spaces) or GROUPS; a ValueError naming ``option``, the unknown and the
    known ones."""
    known = {name for name, *_ in PARAMETERS}
    out: list[str] = []
    for word in (w.strip() for w in text.split(",")):
        name = " ".join(word.replace("-", " ").replace("_", " ").split()).lower()
        if name in GROUPS:
            out += [n for n in GROUPS[name] if n not in out]
        elif name in known:
            out += [] if name in out else [name]
        else:
            raise ValueError(
                f"{option}: no parameter {word!r}; name them from "
                + ", ".join(n.replace(" ", "-") for n, *_ in PARAMETERS)
                + " or the groups " + ", ".join(GROUPS) + " (comma-separated)")
    return tuple(out)


def nominal_trial(servo: Servo, contact_time: float = 0.002) -> Trial:
    """The robot as described: every factor 1, ``servo``'s own deadband, rotor
    inertia and friction, no switch delay, the floor's ``contact_time`` (the loop's)."""
    return Trial(index=0, mass_scale=(1.0,) * 3, inertia_scale=(1.0,) * 3,
                 servo_gain=1.0, deadband_us=servo.deadband_us, servo_speed=1.0,
                 rotor_inertia=servo.rotor_inertia, friction=servo.friction,
                 switch_delay=0.0, contact_time=contact_time)


def measured(trials: list[Trial], names: tuple[str, ...], fraction: float,
             nominal: Trial) -> list[Trial]:
    """``trials`` with the ``names`` parameters pulled toward ``nominal`` to
    ``fraction`` of their distance (in log where they are drawn in log), the others
    as drawn: the same robots once those parameters are measured to that share of
    the spread. For every parameter at once this draws what Spread.narrowed does."""
    f = float(fraction)
    if not 0.0 <= f <= 1.0:
        raise ValueError(f"a measured parameter narrows by a fraction in [0, 1], not {fraction:g}")
    pick = {name: (field, seg, log) for name, field, seg, log in PARAMETERS}
    out = []
    for t in trials:
        changes: dict[str, Any] = {}
        for name in names:
            field, seg, log = pick[name]
            drawn, nom = changes.get(field, getattr(t, field)), getattr(nominal, field)
            v, v0 = (drawn, nom) if seg is None else (drawn[seg], nom[seg])
            pulled = v0 * (v / v0) ** f if log else v0 + f * (v - v0)
            if seg is not None:     # one segment of the three
                pulled = tuple(pulled if i == seg else x for i, x in enumerate(drawn))
            changes[field] = pulled
        out.append(replace(t, **changes))
    return out


@dataclass(frozen=True)
class Sensitivity:
    """The first hop's least clearance as a linear function of the drawn parameters."""

    per_sd: tuple[tuple[str, float], ...]   # m per standard deviation, largest first
    r2: float                               # the share of the clearance's variance it explains
    trials: int


def clearance_sensitivity(trials: tuple[dict[str, Any], ...] | list[dict[str, Any]]
                          ) -> Sensitivity | None:
    """The first hop's least clearance fitted by least squares to the standardized
    drawn parameters (DRAWN; the rotor inertia and the contact time by their
    logarithms, as drawn): what the clearance depends on, and so what to measure
    first. None with fewer trials than twice the parameters that vary (the fit
    would follow the noise) or none that flew."""
    flew = [t for t in trials if t.get("min_clearance")]
    y = np.array([t["min_clearance"][0] for t in flew], float)
    cols = [(name, np.array([get(t) for t in flew], float)) for name, get in DRAWN]
    cols = [(name, (c - c.mean()) / c.std()) for name, c in cols if len(c) and c.std() > 0]
    if len(flew) < 2 * len(cols) or not cols:
        return None
    a = np.column_stack([np.ones(len(y))] + [c for _, c in cols])
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    resid = y - a @ coef
    total = float(((y - y.mean()) ** 2).sum())
    r2 = 1.0 - float((resid ** 2).sum()) / total if total > 0 else 0.0
    per_sd = sorted(((name, float(c)) for (name, _), c in zip(cols, coef[1:])),
                    key=lambda nc: -abs(nc[1]))
    return Sensitivity(tuple(per_sd), r2, len(flew))


def monte_carlo(plan: PlanFile, fw: FirmwareFiles, trials: int, hops: int = 3,
                seed: int = 0, workers: int | None = None, spread: Spread = Spread(),
                base: SilOptions = SilOptions(),
                on_trial: Callable[[dict[str, Any]], None] | None = None,
                drawn: list[Trial] | None = None) -> Robustness:
    """``trials`` perturbed runs (or the ``drawn`` ones, e.g. :func:`end_trials`);
    ``on_trial`` is called as each one finishes (progress)."""
    drawn = draw_trials(trials, seed, spread) if drawn is None else drawn
    results: list[dict[str, Any]] = []
    interrupted = False
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_ignore_sigint)
    try:
        futures = [pool.submit(run_trial, plan, fw, t, hops, base) for t in drawn]
        for f in as_completed(futures):
            results.append(f.result())
            if on_trial is not None:
                on_trial(results[-1])
    except KeyboardInterrupt:
        interrupted = True
        # The running trials end (each takes seconds) and count; the rest never start.
        pool.shutdown(wait=True, cancel_futures=True)
        seen = {r["index"] for r in results}
        results += [r for f in futures if f.done() and not f.cancelled()
                    and f.exception() is None and (r := f.result())["index"] not in seen]
    finally:
        pool.shutdown(wait=True)
    return Robustness(tuple(sorted(results, key=lambda r: r["index"])), hops,
                      interrupted=interrupted)


def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the parent, which stops the run; a worker killed by it
    would break the pool instead."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
