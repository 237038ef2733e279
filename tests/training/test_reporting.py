"""The progress line's wait shares: which side of an asynchronous run waits on the other."""

import pytest

from muzero.training import reporting
from muzero.training.reporting import WaitShares, format_waits


def test_wait_shares_charge_each_interval_to_the_sides_waiting_through_it(monkeypatch):
    clock = iter([0.0, 1.0, 3.0, 4.0, 10.0, 12.0])
    monkeypatch.setattr(reporting.time, "perf_counter", lambda: next(clock))
    waits = WaitShares()  # t = 0
    assert waits.shares() == {}  # no tick yet
    waits.tick(learner_waiting=True, selfplay_waiting=False)  # 0 -> 1: the learner waited
    waits.tick(learner_waiting=False, selfplay_waiting=True)  # 1 -> 3: self-play waited
    waits.tick(learner_waiting=False, selfplay_waiting=False)  # 3 -> 4: neither
    assert waits.shares() == pytest.approx({"learner_wait": 0.25, "selfplay_wait": 0.5})
    waits.tick(learner_waiting=True, selfplay_waiting=True)  # 4 -> 10: a new interval
    waits.tick(learner_waiting=False, selfplay_waiting=False)  # 10 -> 12
    assert waits.shares() == pytest.approx({"learner_wait": 0.75, "selfplay_wait": 0.75})


def test_wait_shares_in_the_progress_line():
    assert format_waits({}) == ""
    line = format_waits({"learner_wait": 0.25, "selfplay_wait": 0.0})
    assert line == " | waiting: learner 25% self-play 0%"
