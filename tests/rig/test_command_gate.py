"""The lock-step command gate: who must answer, what is applied, how silence is handled."""

from __future__ import annotations

import math

import pytest

from gear_whine_ros.rig.command_gate import CommandGate

PID, FXLMS = "/drive/steady_torque", "/drive/torque_ripple"


def gate(fade: int = 4) -> CommandGate:
    g = CommandGate(required=(PID,), optional=(FXLMS,), fade_ticks=fade)
    g.start_tick(100)
    return g


def test_ready_when_every_source_answered_the_tick() -> None:
    g = gate()
    assert g.waiting_for() == [PID, FXLMS]
    assert g.offer(PID, 100, 29.0)
    assert not g.ready()
    assert g.offer(FXLMS, 100, 0.5)
    assert g.ready()
    assert g.total() == pytest.approx(29.5)


def test_answers_for_other_ticks_are_ignored() -> None:
    g = gate()
    assert not g.offer(PID, 90, 1.0)  # late
    assert not g.offer(PID, 110, 1.0)  # early
    assert not g.offer("/unknown", 100, 1.0)
    assert g.waiting_for() == [PID, FXLMS]


def test_non_finite_command_holds_the_last_value_and_is_reported_once() -> None:
    g = gate()
    g.offer(PID, 100, 29.0)
    g.start_tick(200)
    for value in (math.nan, math.inf):
        assert g.offer(PID, 200, value)
    assert g.value(PID) == 29.0
    assert len(g.take_messages()) == 1


def test_silent_optional_source_is_dropped_and_fades_out() -> None:
    g = gate(fade=4)
    g.offer(PID, 100, 29.0)
    g.offer(FXLMS, 100, 2.0)
    applied = []
    for tick in range(200, 800, 100):
        g.start_tick(tick)
        g.offer(PID, tick, 29.0)
        if not g.ready():
            assert g.time_out() == []  # only the optional source was silent
        assert g.ready()
        applied.append(g.value(FXLMS))
    assert applied == [2.0, 1.5, 1.0, 0.5, 0.0, 0.0]
    assert any("fades to zero" in m for m in g.take_messages())
    g.start_tick(900)
    g.offer(FXLMS, 900, 1.0)  # it speaks again
    assert g.value(FXLMS) == 1.0
    assert "taken back" in g.take_messages()[0]


def test_silent_required_source_is_reported() -> None:
    g = gate()
    g.offer(FXLMS, 100, 0.1)
    assert g.time_out() == [PID]
    assert not g.ready()


def test_fade_must_be_positive() -> None:
    with pytest.raises(ValueError, match="fade_ticks"):
        CommandGate(required=(PID,), fade_ticks=0)
