"""Software in the loop: the firmware ELF in simavr, in lockstep with MuJoCo.

The plan is packed (pack.py) into a trajectory table, the table is written
over the firmware's flash table area and the firmware runs in simavr
(firmware/sim/lockstep.c, loaded with ctypes). Every physics step of
``ModelOptions.timestep``:

1. the foot switch pin PE4 gets MuJoCo's contact state (closed while a
   sole sphere touches the floor), ``switch_delay`` late;
2. the firmware runs to the end of the step; each frame start latches
   OCR1A/B/C (the hardware double buffer);
3. each servo takes a latched pulse once it has ended (frame start + pulse
   width) as its target and drives its hinge by the one servo law
   (model/servo.py; rotor inertia, back-EMF and gear friction are MuJoCo's,
   ``mjmodel.ServoDrive``);
4. MuJoCo steps.

Time 0 is the AVR's reset. Before the first pulse the servos hold the
plan's standing posture (on the bench: the robot is held until it stands).
Hops are read off the contact itself (not the switch): a flight is contact
lost for at least ``MIN_FLIGHT``.

A hop-to-rest plan (method ``hoprest``: launch, flight, stance = landing,
rest and push-off) is also judged hop by hop by the one hop-to-rest
judgement (judge.py), each hop from its push-off start to the next one, as
the firmware's phases put them: hop 1 pushes off at the launch phase's first
frame, every later hop at the stance frame that ends the landing and rest.
Its table is packed for N hops, and the firmware ends the run itself: the
N-th touchdown starts the stance as every other does, its landing plays up
to where the targets reach the rest, and the run ends holding them, the
rest posture (the table's ``stop_frames``,
shared/trajectory_format/README.md). The loop stops where the N-th hop's
next push-off would start, so the last hop's rest is judged over the same
window as every other hop's (docs/closed-loop.md).
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hopbot.model import joints
from hopbot.model import kinematics as kin
from hopbot.model.robot import Robot
from hopbot.model.servo import Servo
from hopbot.planfile import PlanFile, Reference
from hopbot.planner import checks as chk
from hopbot.sim import mjmodel as mm
from hopbot.sim.judge import HopResult as JudgedHop
from hopbot.sim.judge import JudgeOptions, Track, consecutive, describe, judge, planned_figures
from hopbot.sim.servo_replay import Frames
from hopbot.table import layout as L
from hopbot.table.codec import TableError, encode
from hopbot.table.elf import symbol_address
from hopbot.table.pack import PackOptions, pack_plan

FIRMWARE_ENV = "HOPBOT_FIRMWARE"   # the firmware source directory, when not passed
DEFAULT_FIRMWARE = Path("firmware")  # relative to the current directory: the checkout root
MIN_FLIGHT = 0.010          # s of lost contact that counts as a flight
FALLEN_HIP = 0.15           # m: hip below this is a fall
SAMPLE_EVERY = 4            # record every 4th physics step (1 ms)


class SilError(ValueError):
    """The firmware or the lockstep library cannot be built or loaded."""


@dataclass(frozen=True)
class FirmwareFiles:
    elf: Path
    library: Path
    table_addr: int
    phase_addr: int          # data-space address of ctl_phase_id


def firmware_source(source_dir: str | Path | None = None,
                    environ: Mapping[str, str] = os.environ) -> Path:
    """The firmware source directory: ``source_dir``, else $HOPBOT_FIRMWARE, else
    ./firmware (run from the checkout). An installed hopbot has no firmware
    sources of its own, so it never guesses from where the package lies."""
    chosen = source_dir or environ.get(FIRMWARE_ENV) or DEFAULT_FIRMWARE
    source = Path(chosen).resolve()
    if not (source / "Makefile").is_file() or not (source / "sim" / "lockstep.c").is_file():
        raise SilError(f"no firmware sources in {source}: pass --firmware DIR (the hopbot "
                       f"checkout's firmware/) or set {FIRMWARE_ENV}, or run from the checkout")
    return source


def build_firmware(build_dir: Path | None = None,
                   source_dir: str | Path | None = None) -> FirmwareFiles:
    """Build the firmware ELF and liblockstep.so (make -C firmware all lockstep)."""
    source = firmware_source(source_dir)
    build_dir = Path(build_dir or source / "build").resolve()
    missing = [t for t in ("avr-gcc", "avr-nm", "cc", "make") if shutil.which(t) is None]
    if missing or not Path("/usr/include/simavr/sim_avr.h").exists():
        raise SilError(f"firmware tools missing ({', '.join(missing) or 'libsimavr-dev'}): "
                       "run `make firmware-deps`")
    res = subprocess.run(["make", "-s", "-C", str(source), f"BUILD={build_dir}",
                          "all", "lockstep"], capture_output=True, text=True)
    if res.returncode:
        raise SilError(f"firmware build failed:\n{res.stdout}\n{res.stderr}")
    elf = build_dir / "hopbot.elf"
    return FirmwareFiles(elf=elf, library=build_dir / "liblockstep.so",
                         table_addr=symbol_address(elf, "hb_table"),
                         phase_addr=symbol_address(elf, "ctl_phase_id") - 0x800000)


@contextmanager
def _quiet_stdout() -> Iterator[None]:
    """The C stdout (file descriptor 1) sent to /dev/null for the block.

    simavr's ELF loader prints "Loaded 16306 .text at address 0x0" and
    "Loaded 6 .data" to stdout on every load (each closed-loop run, every
    robustness trial). Its errors go to stderr, which stays. C stdio
    buffers the lines, so both sides of the swap flush it.
    """
    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    libc.fflush(None)
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        libc.fflush(None)
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


class Avr:
    """One simavr instance of the firmware (a ctypes handle; close() it)."""

    def __init__(self, fw: FirmwareFiles, table: bytes) -> None:
        lib = ctypes.CDLL(str(fw.library))
        lib.ls_open.restype = ctypes.c_void_p
        lib.ls_open.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_uint32,
                                ctypes.c_uint32]
        for name in ("ls_run_to", "ls_set_switch", "ls_latched", "ls_frames", "ls_cycle",
                     "ls_frame0", "ls_period", "ls_started", "ls_peek", "ls_close",
                     "ls_latched_watch"):
            getattr(lib, name).argtypes = [ctypes.c_void_p]
        lib.ls_run_to.argtypes = [ctypes.c_void_p, ctypes.c_uint64]
        lib.ls_set_switch.argtypes = [ctypes.c_void_p, ctypes.c_int]
        lib.ls_latched.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint16)]
        lib.ls_peek.argtypes = [ctypes.c_void_p, ctypes.c_uint32]
        lib.ls_set_watch.argtypes = [ctypes.c_void_p, ctypes.c_int]
        lib.ls_set_watch.restype = None
        for name in ("ls_frames", "ls_cycle", "ls_frame0", "ls_period"):
            getattr(lib, name).restype = ctypes.c_uint64
        lib.ls_close.restype = None
        lib.ls_latched.restype = None
        lib.ls_set_switch.restype = None
        self._lib = lib
        with _quiet_stdout():
            self._h = lib.ls_open(str(fw.elf).encode(), table, len(table), fw.table_addr)
        if not self._h:
            raise SilError(f"simavr cannot load {fw.elf} with the table")
        lib.ls_set_watch(self._h, fw.phase_addr)
        self._buf = (ctypes.c_uint16 * 3)()

    def run_to(self, cycle: int) -> int:
        return int(self._lib.ls_run_to(self._h, cycle))

    def set_switch(self, closed: bool) -> None:
        self._lib.ls_set_switch(self._h, int(closed))

    @property
    def frames(self) -> int:
        return int(self._lib.ls_frames(self._h))

    @property
    def cycle(self) -> int:
        return int(self._lib.ls_cycle(self._h))

    @property
    def frame0(self) -> int:
        return int(self._lib.ls_frame0(self._h))

    @property
    def period(self) -> int:
        return int(self._lib.ls_period(self._h))

    def latched(self) -> tuple[int, int, int]:
        self._lib.ls_latched(self._h, self._buf)
        return (int(self._buf[0]), int(self._buf[1]), int(self._buf[2]))

    def phase_id(self) -> int:
        """ctl_phase_id as it was at the last frame start (before that frame's work)."""
        return int(self._lib.ls_latched_watch(self._h))

    def close(self) -> None:
        if self._h:
            self._lib.ls_close(self._h)
            self._h = None

    def __enter__(self) -> "Avr":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class SilOptions:
    hops: int = 3
    servo: Servo | None = None                  # default: the plan robot's
    model: mm.ModelOptions = field(default_factory=mm.ModelOptions)
    pack: PackOptions | None = None             # default: pack_options
    switch_delay: float = 0.0                   # s, contact -> PE4 edge
    mass_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)      # per segment
    inertia_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    # s simulated after the last planned hop (a hop-to-rest run stops sooner: at the
    # N-th hop's next push-off)
    after: float = 0.6
    stop_on_fall: bool = True
    judge: JudgeOptions = field(default_factory=JudgeOptions)   # hop-to-rest plans


@dataclass(frozen=True)
class HopResult:
    index: int
    liftoff_time: float
    touchdown_time: float
    phase_start_time: float | None   # frame start of the firmware phase that pushed off
    takeoff_x: float
    landing_x: float                 # from the take-off foot
    apex_rise: float                 # COG apex above the take-off COG height
    foot_apex: float
    clearance: dict[str, float]
    landed: bool
    cleared: bool
    planned: Reference

    @property
    def min_clearance(self) -> float:
        return min(self.clearance.values())

    @property
    def push_time(self) -> float | None:
        return None if self.phase_start_time is None else self.liftoff_time - self.phase_start_time

    @property
    def flight_time(self) -> float:
        return self.touchdown_time - self.liftoff_time

    def errors(self) -> dict[str, float]:
        """Loop minus plan."""
        p = self.planned
        out = {"flight_time": self.flight_time - p.flight_time,
               "apex_rise": self.apex_rise - p.apex_rise,
               "foot_apex": self.foot_apex - p.foot_apex,
               "landing_x": self.landing_x - p.landing_x,
               "min_clearance": self.min_clearance - p.min_clearance}
        if self.push_time is not None:
            push = p.launch_time if self.index == 0 else p.stance_time
            out["liftoff_time"] = self.push_time - push
        return out


@dataclass(frozen=True)
class SilSeries:
    t: np.ndarray
    theta: np.ndarray         # (n, 3) absolute angles
    servo: np.ndarray         # (n, 3) ankle, knee, hip
    setpoint: np.ndarray      # (n, 3) the servos' targets: the last pulses' angles
    torque: np.ndarray        # (n, 3) the servos' drive (before back-EMF and friction)
    foot: np.ndarray          # (n, 2) ankle F
    foot_angle: np.ndarray    # (n,)
    cog: np.ndarray           # (n, 2)
    contact: np.ndarray       # (n,) bool
    frame_t: np.ndarray       # frame start times
    pulses: np.ndarray        # (frames, 3) latched ticks
    phase: np.ndarray         # (frames,) firmware phase id at the frame start


@dataclass(frozen=True)
class SilResult:
    robot: Robot
    obstacle: chk.Obstacle
    requested: int
    hops: tuple[HopResult, ...]
    series: SilSeries
    fell: bool
    sim_time: float
    wall_time: float
    judged: tuple[JudgedHop, ...] | None = None       # a hop-to-rest plan's hops (judge.py)
    planned_figures: Mapping[str, float] | None = None   # what they are held against

    @property
    def realtime_factor(self) -> float:
        return self.sim_time / self.wall_time

    def consecutive_ok(self) -> int:
        """Hops in a row from the first that count: by the hop-to-rest judgement for
        a hop-to-rest plan, else those that clear and land."""
        if self.judged is not None:
            return consecutive(self.judged)
        n = 0
        for h in self.hops:
            if not (h.cleared and h.landed):
                break
            n += 1
        return n

    @property
    def ok(self) -> bool:
        return self.consecutive_ok() >= self.requested


def pack_options(options: SilOptions) -> PackOptions:
    """``options.pack``, else a table of ``options.hops`` hops: the firmware ends the
    run (a hop-to-rest plan's in its rest posture after the last landing)."""
    return options.pack if options.pack is not None else PackOptions(hops=options.hops)


def table_for(plan: PlanFile, options: SilOptions) -> bytes:
    try:
        table, _ = pack_plan(plan, pack_options(options))
    except TableError as exc:
        raise SilError(f"the plan's table does not fit the firmware's flash table area "
                       f"(hb_table): {exc}") from exc
    return encode(table)


def standing_model(robot: Robot, plan: PlanFile, options: mm.ModelOptions):
    """MuJoCo model and data of the robot standing in the plan's posture, and
    that posture's servo angles (what the servos hold before the launch)."""
    import mujoco

    model, data = mm.build(robot, options)
    stand = np.asarray(plan.stand, float)
    mm.set_state(model, data, np.asarray(plan.stand_theta, float), float(stand[0]), np.zeros(2))
    mujoco.mj_forward(model, data)
    return model, data, stand


def loop_model(robot: Robot, plan: PlanFile, options: SilOptions):
    """The loop's MuJoCo model and data standing in the plan's posture, that posture's
    servo angles, and the servos on its hinges (``options.servo``, else the plan
    robot's; their drive train replaces the model's ankle armature)."""
    model, data, stand = standing_model(robot, plan, options.model)
    return model, data, stand, mm.ServoDrive.on(model, options.servo or plan.robot.servo)


def run_sil(plan: PlanFile, fw: FirmwareFiles, options: SilOptions = SilOptions(),
            table: bytes | None = None) -> SilResult:
    """Run the packed plan on the firmware in the loop; ``table`` overrides the packing."""
    import mujoco

    robot = plan.robot.scaled(options.mass_scale, options.inertia_scale)   # the "real" robot
    obstacle = plan.obstacle.box
    planned = plan.reference
    data_table = table if table is not None else table_for(plan, options)
    if len(data_table) > L.CAPACITY:
        raise SilError(f"the table is {len(data_table)} bytes, the firmware's flash table "
                       f"area (hb_table) holds {L.CAPACITY}")
    pack = pack_options(options)
    # A hop-to-rest run is judged up to where the N-th stance's push-off would start
    # (its landing and rest frames after its start; the firmware holds the rest
    # posture from the landing's end on); a steady cycle runs to t_end.
    hoprest = plan.method == "hoprest"
    n_rest = len(Frames.of(plan).landing) if hoprest else 0
    t_stop = np.inf
    stances = 0
    model, data, stand, drive = loop_model(robot, plan, options)
    bank = drive.bank
    dt = model.opt.timestep
    servo_state = bank.start(stand)

    t_end = (pack.idle + planned.launch_time + options.hops
             * (planned.flight_time + planned.stance_time) + options.after + 0.1)
    n_steps = int(np.ceil(t_end / dt))
    cpu = float(L.CPU_HZ)
    rec: dict[str, list] = {k: [] for k in ("t", "theta", "servo", "setpoint", "torque",
                                            "foot", "foot_angle", "contact", "theta_dot",
                                            "foot_v", "heel", "toe")}
    frame_t: list[float] = []
    pulses: list[tuple[int, int, int]] = []
    phases: list[int] = []
    arrivals: list[tuple[float, int, float]] = []       # (time, joint, us)
    switch_queue: list[tuple[float, bool]] = []
    switch_state = True
    contact_prev = True
    fell = False
    wall0 = time.perf_counter()
    with Avr(fw, data_table) as avr:
        avr.set_switch(True)
        frames_seen = 0
        for k in range(n_steps):
            t = k * dt
            # 1. foot switch (delayed contact)
            while switch_queue and switch_queue[0][0] <= t + 1e-12:
                state = switch_queue.pop(0)[1]
                if state != switch_state:
                    avr.set_switch(state)
                    switch_state = state
            # 2. firmware to the end of the step
            avr.run_to(int(round((t + dt) * cpu)))
            nf = avr.frames
            while frames_seen < nf:
                start = (avr.frame0 + frames_seen * avr.period) / cpu
                # The latch of the newest frame; frames never come closer than a step.
                p = avr.latched()
                frame_t.append(start)
                pulses.append(p)
                phases.append(avr.phase_id())
                if phases[-1] == L.KIND_STANCE and (len(phases) < 2 or phases[-2] != L.KIND_STANCE):
                    stances += 1
                    if hoprest and stances == options.hops:
                        t_stop = start + n_rest * avr.period / cpu
                for j in range(3):
                    us = p[j] * 1e6 / L.TIMER_HZ
                    arrivals.append((start + us * 1e-6, j, us))
                frames_seen += 1
            # 3. servos
            if arrivals and min(a[0] for a in arrivals) <= t + dt:
                due = [a for a in arrivals if a[0] <= t + dt]
                arrivals = [a for a in arrivals if a[0] > t + dt]
                pulse_us = np.array([np.nan, np.nan, np.nan])
                for _, j, u in due:
                    pulse_us[j] = u
                servo_state = bank.receive(servo_state, pulse_us)
            tau = drive.apply(data, servo_state)
            # 4. physics
            mujoco.mj_step(model, data)
            servo_state = bank.step(servo_state, dt)
            contact = data.ncon > 0
            if contact != contact_prev:
                switch_queue.append((t + dt + options.switch_delay, contact))
                contact_prev = contact
            last = t + dt >= t_stop
            if last or k % SAMPLE_EVERY == 0 or contact != (rec["contact"][-1] if rec["contact"]
                                                            else True):
                theta, foot, ankle = mm.paper_state(data)
                theta_dot, foot_v = mm.paper_rates(data)
                heel, toe = mm.floor_contacts(model, data)
                rec["theta_dot"].append(theta_dot)
                rec["foot_v"].append(foot_v)
                rec["heel"].append(heel)
                rec["toe"].append(toe)
                rec["t"].append(t + dt)
                rec["theta"].append(theta)
                foot_angle = float(joints.foot_angle(theta, (ankle,)))
                rec["servo"].append(joints.servo_angles(theta, foot_angle))
                rec["setpoint"].append(servo_state.target.copy())
                rec["torque"].append(tau.copy())
                rec["foot"].append(foot)
                rec["foot_angle"].append(foot_angle)
                rec["contact"].append(contact)
                hip = kin.joints(robot, theta, foot)[2, 1]
                if options.stop_on_fall and hip < FALLEN_HIP:
                    fell = True
                    break
            if last:
                break
    wall = time.perf_counter() - wall0
    arr = {k: np.asarray(v) for k, v in rec.items()}
    cog = arr["foot"] + kin.cog(robot, arr["theta"])
    series = SilSeries(t=arr["t"], theta=arr["theta"], servo=arr["servo"],
                       setpoint=arr["setpoint"], torque=arr["torque"], foot=arr["foot"],
                       foot_angle=arr["foot_angle"], cog=cog, contact=arr["contact"].astype(bool),
                       frame_t=np.asarray(frame_t), pulses=np.asarray(pulses, int).reshape(-1, 3),
                       phase=np.asarray(phases, int))
    hops = hops_of(robot, series, obstacle, planned, fell)
    judged = figures = None
    if hoprest:
        track = Track.of(robot, arr["t"], arr["theta"], arr["theta_dot"], arr["foot"],
                         arr["foot_v"], arr["foot_angle"], arr["heel"], arr["toe"])
        judged = judge(track, *hoprest_windows(series, n_rest, options.hops), obstacle,
                       options.judge)
        figures = planned_figures(plan)
    return SilResult(robot=robot, obstacle=obstacle, requested=options.hops, hops=hops,
                     series=series, fell=fell, sim_time=float(series.t[-1]), wall_time=wall,
                     judged=judged, planned_figures=figures)


def hoprest_windows(s: SilSeries, n_rest: int, hops: int) -> tuple[list[float], list[float]]:
    """Push-off start and end of each of the first ``hops`` hops of a hop-to-rest run,
    from the firmware's phases: hop 1 pushes off at the launch phase's first frame,
    hop k + 1 at frame ``n_rest`` of the k-th stance (its landing and rest come first);
    a hop ends where the next one pushes off, the last at the end of the run."""
    ph, ft = s.phase, s.frame_t
    launch = np.nonzero(ph == L.KIND_LAUNCH)[0]
    if not launch.size:
        return [], []
    stance = np.nonzero((ph == L.KIND_STANCE) & np.r_[True, ph[:-1] != L.KIND_STANCE])[0]
    period = float(ft[1] - ft[0])
    pushes = [float(ft[launch[0]])] + [float(ft[i]) + n_rest * period for i in stance]
    ends = pushes[1:] + [float(s.t[-1])]
    return pushes[:hops], ends[:hops]


def _flights(t: np.ndarray, contact: np.ndarray) -> list[tuple[int, int]]:
    """(lift-off index, touchdown index) of every contact loss >= MIN_FLIGHT."""
    out = []
    i, n = 1, len(t)
    while i < n:
        if contact[i - 1] and not contact[i]:
            j = i
            while j < n and not contact[j]:
                j += 1
            if t[min(j, n - 1)] - t[i] >= MIN_FLIGHT:
                out.append((i, j))
            i = j
        i += 1
    return out


def _phase_start(series: SilSeries, before: float, after: float) -> float | None:
    """Frame start of the launch or stance phase that began in (after, before], if any."""
    ft, ph = series.frame_t, series.phase
    idx = np.nonzero((ft <= before) & (ft > after) & np.isin(ph, (L.KIND_LAUNCH, L.KIND_STANCE)))[0]
    if not idx.size:
        return None
    k = int(idx[-1])
    kind = ph[k]
    while k > 0 and ph[k - 1] == kind and ft[k - 1] > after:
        k -= 1
    return float(ft[k])


def hops_of(robot: Robot, s: SilSeries, obstacle: chk.Obstacle, planned: Reference,
            fell: bool) -> tuple[HopResult, ...]:
    """Every flight of a recorded run, judged against the plan and the obstacle."""
    out = []
    flights = _flights(s.t, s.contact)
    for n, (i, j) in enumerate(flights):
        landed_in_run = j < len(s.t)
        x0 = float(s.foot[i - 1, 0])
        ob = chk.Obstacle(obstacle.height, obstacle.length, x0 + obstacle.near_edge_x)
        sl = slice(i, j)
        segs = chk.body_segments(robot, s.theta[sl], s.foot[sl], s.foot_angle[sl])
        clear = {name: float(chk.segment_clearance(a, b, ob).min()) for name, (a, b)
                 in segs.items()}
        jj = min(j, len(s.t) - 1)
        landing_x = float(s.foot[jj, 0]) - x0
        # Standing on after the touchdown: no fall before the next lift-off (or the end).
        nxt = flights[n + 1][0] if n + 1 < len(flights) else len(s.t)
        stays = not (fell and nxt == len(s.t))
        landed = bool(landed_in_run and stays and landing_x - robot.heel >= obstacle.far_edge_x)
        out.append(HopResult(
            index=n, liftoff_time=float(s.t[i]), touchdown_time=float(s.t[jj]),
            phase_start_time=_phase_start(
                s, float(s.t[i]), float(s.t[flights[n - 1][1] - 1]) if n else -1.0),
            takeoff_x=x0,
            landing_x=landing_x, apex_rise=float(s.cog[sl, 1].max() - s.cog[i, 1]),
            foot_apex=float(s.foot[sl, 1].max()), clearance=clear, landed=landed,
            cleared=min(clear.values()) > 0.0, planned=planned))
    return tuple(out)


def launch_time(result: SilResult) -> float:
    """Start of the launch phase (the first frame the firmware runs it), s of simulation.

    Text and plots give times from here ("from the launch"); 0 without a series.
    """
    s = result.series
    if s is None:
        return 0.0
    idx = np.nonzero(np.asarray(s.phase) == L.KIND_LAUNCH)[0]
    return float(s.frame_t[idx[0]]) if idx.size else 0.0


def summary(result: SilResult) -> str:
    if result.judged is not None and result.planned_figures is not None:
        return _hoprest_summary(result, result.judged, result.planned_figures)
    t0 = launch_time(result)
    lines = [f"{len(result.hops)} flight(s) in {result.sim_time:.3f} s simulated, "
             f"{result.wall_time:.2f} s wall ({result.realtime_factor:.1f}x real time)"
             + ("; the robot FELL" if result.fell else "")
             + f"; times below from the launch (at {t0:.3f} s of simulation)"]
    for h in result.hops:
        e = h.errors()
        # Without the firmware (replay) or a phase start before it, no push-off is timed.
        push = ("no push-off measured" if h.push_time is None else
                f"push {h.push_time * 1000:.1f} ms, error {e['liftoff_time'] * 1000:+.1f} ms")
        lines.append(
            f"hop {h.index}: lift-off {h.liftoff_time - t0:.4f} s ({push}), touchdown "
            f"{h.touchdown_time - t0:.4f} s, flight {h.flight_time * 1000:.1f} ms "
            f"({e['flight_time'] * 1000:+.1f}), apex rise {h.apex_rise * 1000:.1f} mm "
            f"({e['apex_rise'] * 1000:+.1f}), clearance {h.min_clearance * 1000:.1f} mm "
            f"(plan {h.planned.min_clearance * 1000:.1f}), landing {h.landing_x:.3f} m; "
            f"{'clears' if h.cleared else 'HITS'}, {'lands' if h.landed else 'does NOT land'}")
    lines.append(f"{result.consecutive_ok()} consecutive hop(s) clear and land "
                 f"(requested {result.requested})")
    return "\n".join(lines)


def _hoprest_summary(result: SilResult, judged: tuple[JudgedHop, ...],
                     f: Mapping[str, float]) -> str:
    """A hop-to-rest run: every hop as judged (judge.py), against the plan's figures."""
    lines = [f"{len(judged)} hop(s) in {result.sim_time:.3f} s simulated, "
             f"{result.wall_time:.2f} s wall ({result.realtime_factor:.1f}x real time)"
             + ("; the robot FELL" if result.fell else "")
             + "; times from each hop's push-off start",
             f"plan : lift-off {f['liftoff'] * 1e3:.1f} ms, touchdown "
             f"{f['touchdown'] * 1e3:.1f} ms, apex {f['apex'] * 1e3:.1f} mm, landing "
             f"{f['landing_x'] * 1e3:.1f} mm"]
    lines += [describe(h, f) for h in judged]
    lines.append(f"{result.consecutive_ok()} of {result.requested} requested hops count "
                 "in a row")
    return "\n".join(lines)


def result_to_dict(result: SilResult) -> dict[str, Any]:
    judged = None
    if result.judged is not None and result.planned_figures is not None:
        f = result.planned_figures
        judged = {"planned": dict(f),
                  "hops": [dict(h.to_dict(), errors=h.errors(f)) for h in result.judged]}
    return {
        "requested": result.requested, "ok": result.ok, "fell": result.fell,
        "consecutive_ok": result.consecutive_ok(), "sim_time": result.sim_time,
        "wall_time": result.wall_time, "realtime_factor": result.realtime_factor,
        "hops": [{"index": h.index, "liftoff_time": h.liftoff_time,
                  "touchdown_time": h.touchdown_time, "phase_start_time": h.phase_start_time,
                  "push_time": h.push_time, "flight_time": h.flight_time,
                  "takeoff_x": h.takeoff_x, "landing_x": h.landing_x,
                  "apex_rise": h.apex_rise, "foot_apex": h.foot_apex,
                  "clearance": h.clearance, "cleared": h.cleared, "landed": h.landed,
                  "errors": h.errors()} for h in result.hops],
        "planned": result.hops[0].planned.to_dict() if result.hops else None,
        "hoprest": judged,
    }
