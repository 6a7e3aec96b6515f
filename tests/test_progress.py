"""Progress and Ctrl-C of the long commands (plan, limits, robustness, sil --tune).

The optimizers and the loop are replaced by stand-ins: what is under test is
the display and that a KeyboardInterrupt keeps what was found so far.
"""

import io

import numpy as np
import pytest

from hopbot.cli import EXIT_INTERRUPTED, main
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


@pytest.mark.parametrize("argv", [["plan"], ["limits"]])
def test_ctrl_c_in_the_optimizer_exits_130_and_writes_nothing(argv, monkeypatch, capsys,
                                                               tmp_path):
    """IPOPT interrupted: no traceback, no plan file, exit 130."""
    from hopbot.planner import hoprest_plan

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt
    monkeypatch.setattr(hoprest_plan, "plan_cycle", interrupted)
    out = tmp_path / "plan.json"
    assert main([*argv, "-o", str(out)]) == EXIT_INTERRUPTED
    assert "interrupted" in capsys.readouterr().err
    assert not out.exists()


def test_an_interrupted_ipopt_is_an_interrupt_not_a_failed_stage(robot, monkeypatch):
    """CasADi reports Ctrl-C inside IPOPT as a failed solve (a RuntimeError); the
    solve turns it back into KeyboardInterrupt, so the stages stop instead of
    going on from a failure."""
    import signal

    import casadi

    from hopbot.planner import hoprest as hr

    nlp = hr.HopToRest(robot, with_obstacle=False, use_cap=3.0)

    def ctrl_c_inside_ipopt(self):
        try:
            signal.raise_signal(signal.SIGINT)
        except KeyboardInterrupt:
            raise RuntimeError("nlpsol process failed") from None
    monkeypatch.setattr(casadi.Opti, "solve", ctrl_c_inside_ipopt)
    with pytest.raises(KeyboardInterrupt):
        nlp.solve(max_iter=1)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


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
