"""The loop's obstacle limit (sim/loop_limit.py, `hopbot limits --loop N`): the
ladder, the climb's stops and warm starts, and the command's exits. The climb's
planner and loop are stood in for here (each rung is minutes of IPOPT); the
slow test climbs for real."""

from types import SimpleNamespace

import pytest

from hopbot.cli import EXIT_INFEASIBLE, EXIT_INPUT, EXIT_OK, EXIT_VIOLATIONS, main
from hopbot.planfile import plan_file, read_plan
from hopbot.planner.hoprest_plan import CycleOptions
from hopbot.sim import loop_limit as ll


def test_the_ladder_rises_by_its_step_to_its_top():
    assert ll.heights(0.01, 0.005, 0.02) == (0.01, 0.015, 0.02)
    assert ll.heights(0.01, 0.005, 0.024) == (0.01, 0.015, 0.02)
    assert ll.heights(0.01, 0.005, 0.01) == (0.01,)
    for bad in ((0.0, 0.005, 0.02), (0.01, 0.0, 0.02), (0.02, 0.005, 0.01)):
        with pytest.raises(ValueError, match="a ladder needs"):
            ll.heights(*bad)


def rung(h, hops=5, binding=""):
    return ll.Rung(height=h, drive=0.8, binding=binding, hops=hops, why="", seconds=1.0)


def test_the_highest_is_that_of_the_unbroken_climb():
    ladder = ll.Ladder((rung(0.01), rung(0.015), rung(0.02, hops=3)), 5, None, False)
    assert ladder.highest.height == 0.015
    assert ll.Ladder((rung(0.01, hops=4),), 5, None, False).highest is None
    assert ll.Ladder((rung(0.01, hops=None, binding="drive"),), 5, None, False).highest is None
    # a rung that passes above one that fails does not count: the climb is unbroken
    assert ll.Ladder((rung(0.01), rung(0.015, hops=0), rung(0.02)), 5, None,
                     False).highest.height == 0.01


class FakePlanner:
    """plan_cycle's stand-in: a drive per height, binding above ``cap``; records the
    obstacle and the start each rung is planned from."""

    def __init__(self, cap=1.0):
        self.calls, self.cap = [], cap

    def __call__(self, robot, obstacle, options, pulse_step_us=None, start=None):
        self.calls.append((obstacle.height, start, options.objective))
        drive = 0.5 + 10 * obstacle.height
        sol = SimpleNamespace(peak_use=drive, solve_time=2.0, tag=obstacle.height)
        return SimpleNamespace(binding="servo drive" if drive > self.cap else "",
                               solution=sol, stages=(sol, sol), plan=obstacle.height)


def test_the_climb_warm_starts_each_rung_from_the_one_below_and_stops_at_the_first_failure(
        monkeypatch):
    planner = FakePlanner()
    monkeypatch.setattr(ll, "plan_cycle", planner)
    # the loop makes every hop up to 15 mm, 2 of 5 at 20 mm
    monkeypatch.setattr(ll, "play", lambda cycle, fw, hops: (
        (hops, "", f"plan {cycle.plan}") if cycle.plan < 0.0175 else (2, "heel short", None)))
    seen = []
    out = ll.climb(None, CycleOptions(objective="margin"), None, (0.01, 0.015, 0.02, 0.025),
                   hops=5, on_rung=seen.append)
    assert [c[0] for c in planner.calls] == [0.01, 0.015, 0.02]      # 25 mm not tried
    assert planner.calls[0][1] is None                                # options' start
    assert planner.calls[1][1][0].tag == 0.01 and planner.calls[2][1][0].tag == 0.015
    assert {c[2] for c in planner.calls} == {"use"}                  # least drive
    assert [r.hops for r in out.rungs] == [5, 5, 2] and out.rungs[2].why == "heel short"
    assert out.highest.height == 0.015 and out.plan == "plan 0.015"
    assert not out.reached_top and seen == list(out.rungs)
    assert out.rungs[0].seconds == 4.0


def test_a_rung_that_breaks_a_margin_is_not_played(monkeypatch):
    monkeypatch.setattr(ll, "plan_cycle", FakePlanner(cap=0.66))
    played = []
    monkeypatch.setattr(ll, "play", lambda cycle, fw, hops: played.append(cycle.plan)
                        or (hops, "", cycle.plan))
    out = ll.climb(None, CycleOptions(), None, (0.01, 0.015, 0.02), hops=3)
    assert played == [0.01, 0.015]
    assert out.rungs[-1].hops is None and out.rungs[-1].binding == "servo drive"
    assert out.highest.height == 0.015
    top = ll.climb(None, CycleOptions(), None, (0.01, 0.015), hops=3)
    assert top.reached_top and top.highest.height == 0.015
    with pytest.raises(ValueError, match="must rise"):
        ll.climb(None, CycleOptions(), None, (0.02, 0.01))


def test_ladder_options_without_loop_are_refused(capsys):
    assert main(["limits", "--rise", "0.002"]) == EXIT_INPUT
    assert "--rise: options of the loop's ladder; add --loop N" in capsys.readouterr().err
    assert main(["limits", "--loop", "2", "--solution-out", "x.json"]) == EXIT_INPUT
    assert "--solution-out and --loop" in capsys.readouterr().err


@pytest.fixture
def fake_climb(monkeypatch, default_cycle):
    """`hopbot limits --loop` with the firmware build and the climb stood in for; the
    climb's rungs are set per test, its plan the default plan's."""
    from hopbot.sim import sil
    monkeypatch.setattr(sil, "build_firmware", lambda *a, **k: "fw")
    data = plan_file(default_cycle.plan)
    got = {}

    def use(rungs, top=False):
        def climb(robot, options, fw, ladder, hops=5, length=0.01, pulse_step_us=None,
                  on_rung=None):
            got.update(ladder=ladder, hops=hops, options=options, fw=fw)
            for r in rungs:
                on_rung(r)
            return ll.Ladder(tuple(rungs), hops, data if rungs[0].passed(hops) else None, top)
        monkeypatch.setattr(ll, "climb", climb)
        return got
    return use, data


def test_limits_loop_prints_the_climb_and_writes_the_highest_plan(tmp_path, capsys,
                                                                   fake_climb):
    use, data = fake_climb
    got = use([rung(0.01, hops=2), rung(0.015, hops=2), rung(0.02, hops=1)])
    out = tmp_path / "loop.json"
    assert main(["limits", "--loop", "2", "--rise", "0.005", "--top", "0.02",
                 "--rest", "3", "--servo-scale", "2", "-o", str(out)]) == EXIT_OK
    assert got["ladder"] == (0.01, 0.015, 0.02) and got["hops"] == 2
    assert got["options"].rest == 3.0 and got["options"].servo_scale == 2.0
    text = capsys.readouterr().out
    assert "highest obstacle through the loop: 15 mm high x 10 mm long, 2 of 2 hops\n" in text
    assert "| 20 | 0.800 | keeps every margin | 1 of 2 |" in text
    assert read_plan(out).obstacle == data.obstacle


def test_limits_loop_says_when_even_the_first_rung_fails(capsys, fake_climb):
    use, _ = fake_climb
    use([rung(0.01, hops=None, binding="servo drive: 2.08 of the DC line")])
    assert main(["limits", "--loop", "5"]) == EXIT_INFEASIBLE
    assert ("the 10 mm obstacle does not pass the loop: servo drive: 2.08"
            in capsys.readouterr().err)
    use([ll.Rung(0.01, 0.8, "", 0, "at rest 0.00 s", 1.0)])
    assert main(["limits", "--loop", "5"]) == EXIT_VIOLATIONS
    assert "does not pass the loop: at rest 0.00 s" in capsys.readouterr().err
    use([rung(0.01), rung(0.015)], top=True)
    assert main(["limits", "--loop", "5", "--top", "0.015"]) == EXIT_OK
    assert "the ladder's top, raise --top" in capsys.readouterr().out


@pytest.mark.slow
def test_the_strong_servo_climbs_past_the_papers_obstacle_in_the_loop(tmp_path):
    """The real climb (minutes): 2 x S777 at 330 Hz, each rung held 4 s, makes 2
    hops over 10 mm and over 15 mm, the 15 mm rung planned from the 10 mm one's
    solution; the plan written is the 15 mm rung's."""
    from pathlib import Path
    out = tmp_path / "loop.json"
    firmware = Path(__file__).resolve().parents[1] / "firmware"
    code = main(["limits", "--servo-scale", "2", "--frame-rate", "330", "--loop", "2",
                 "--top", "0.015", "--rest", "4", "--firmware", str(firmware), "--build-dir",
                 str(tmp_path / "build"), "-o", str(out)])
    assert code == EXIT_OK
    assert read_plan(out).obstacle.height == pytest.approx(0.015)
