"""Progress and Ctrl-C of the long commands (limits, robustness, sil --tune).

The optimizers and the loop are replaced by stand-ins: what is under test is
the display and that a KeyboardInterrupt keeps what was found so far.
"""

import io
from types import SimpleNamespace

import numpy as np
import pytest

from hopbot.cli import EXIT_INTERRUPTED, main
from hopbot.planner import PlanError, limits
from hopbot.progress import Progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_piped_progress_is_one_line_per_step():
    out = io.StringIO()
    with Progress("robustness", total=3, unit="trial", stream=out) as bar:
        for i in range(3):
            bar.step(f"trial {i}: ok")
    assert out.getvalue().splitlines() == [
        "robustness: trial 1/3: trial 0: ok", "robustness: trial 2/3: trial 1: ok",
        "robustness: trial 3/3: trial 2: ok"]


def test_piped_progress_without_a_total():
    out = io.StringIO()
    with Progress("limits", unit="plan", stream=out) as bar:
        bar.step("10.0 mm: plan")
    assert out.getvalue() == "limits: plan 1: 10.0 mm: plan\n"


def test_terminal_progress_is_a_tqdm_bar():
    out = _Terminal()
    with Progress("sil --tune", total=4, unit="run", stream=out) as bar:
        for _ in range(4):
            bar.step("cost 1.00")
    text = out.getvalue()
    assert "\r" in text and "4/4" in text and "sil --tune" in text
    assert "run/s" in text or "s/run" in text


def _fake_planner(feasible_below: float, interrupt_at: int):
    """plan_hop stand-in: a plan below ``feasible_below`` m; Ctrl-C at call ``interrupt_at``."""
    calls = []

    def plan_hop(robot, height, length, opts):
        calls.append(height)
        if len(calls) == interrupt_at:
            raise KeyboardInterrupt
        if height >= feasible_below:
            raise PlanError(f"stance_cop broken at {height}")
        return SimpleNamespace(choices={"peak_servo_use": 0.9, "solution": [height]})
    return plan_hop, calls


def test_limits_search_keeps_what_it_found_on_ctrl_c(monkeypatch, robot):
    plan_hop, calls = _fake_planner(0.03, interrupt_at=4)
    monkeypatch.setattr(limits, "plan_hop", plan_hop)
    seen = []
    found = limits.highest_obstacle(robot, 0.01, start=0.01, tolerance=0.001,
                                    on_attempt=seen.append)
    # 10 mm and 20 mm plan, 40 mm does not, the bisection's 30 mm is interrupted.
    assert calls == [0.01, 0.02, 0.04, 0.03]
    assert found.interrupted and found.height == 0.02 and found.upper == 0.04
    assert [a.feasible for a in seen] == [True, True, False]
    assert found.plan.choices["solution"] == [0.02]


def test_limits_cli_prints_the_best_so_far_and_exits_130(monkeypatch, capsys):
    plan_hop, _ = _fake_planner(0.03, interrupt_at=4)
    monkeypatch.setattr(limits, "plan_hop", plan_hop)
    assert main(["limits"]) == EXIT_INTERRUPTED
    captured = capsys.readouterr()
    assert "highest obstacle so far 20.0 mm, none at 40.0 mm" in captured.out
    assert "limits: plan 3: 40.0 mm: no plan" in captured.err   # piped: one line a plan


def _trial(plan, fw, trial, hops, base):
    return {"index": trial.index, "ok_hops": hops, "requested": hops,
            "consecutive_ok": hops}


def test_robustness_keeps_finished_trials_on_ctrl_c(monkeypatch):
    """Ctrl-C (here: raised by the progress callback after the 2nd result) cancels the
    trials not started and keeps the finished ones."""
    from hopbot.sim import robustness

    monkeypatch.setattr(robustness, "run_trial", _trial)
    got = []

    def on_trial(t):
        got.append(t["index"])
        if len(got) == 2:
            raise KeyboardInterrupt

    res = robustness.monte_carlo(None, None, 40, hops=2, workers=1, on_trial=on_trial)
    assert res.interrupted
    indices = [t["index"] for t in res.trials]
    assert indices == sorted(indices) and set(got) <= set(indices)
    assert 2 <= len(indices) < 40


def test_tuning_returns_the_best_so_far_on_ctrl_c(monkeypatch):
    from hopbot.sim import servocomp, sil

    costs = iter([5.0, 4.0, 2.5, 3.0])

    def cost(plan, result):
        c = next(costs, None)
        if c is None:
            raise KeyboardInterrupt
        return c

    monkeypatch.setattr(servocomp, "compensate", lambda plan, params, comp: comp)
    monkeypatch.setattr(sil, "run_sil", lambda comp, fw, opts: comp)
    monkeypatch.setattr(servocomp, "_first_hop_cost", cost)
    progress = []
    tuning = servocomp.tune_first_hop(None, None, evaluations=50,
                                      on_evaluation=lambda c, best: progress.append(best))
    assert tuning.interrupted and tuning.evaluations == 4
    assert tuning.cost == 2.5 and tuning.start_cost == 5.0
    assert progress == [5.0, 4.0, 2.5, 2.5]
    # The third evaluation is the best: the start x0, then Nelder-Mead evaluates its
    # initial simplex in order, x0 itself and x0 + 0.25 along x[0] (the launch ankle scale).
    assert dict(tuning.compensation.phase_scale)["launch"] == pytest.approx((1.25, 1.0, 1.0))
    assert np.isfinite(tuning.cost)
