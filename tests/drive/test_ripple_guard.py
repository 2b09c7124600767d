"""The drive guard: saturation, slew rate, watchdog, enable fades, NaN, shutdown."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.drive.ripple_guard import GuardConfig, RippleGuard

FRAME = 1e-3  # [s] a 1 kHz bus frame rate


def _run(guard: RippleGuard, commands, start: float = 0.0, fresh=lambda t: True):
    out = []
    for k, y in enumerate(commands):
        t = start + k * FRAME
        if fresh(t):
            guard.feed(t)
        out.append(guard.command(t, y))
    return np.array(out)


def test_fades_in_then_follows_within_limit_and_slew() -> None:
    cfg = GuardConfig(limit=1.0, slew_rate=200.0, watchdog=0.01, fade_time=0.02)
    g = RippleGuard(cfg)
    t = np.arange(200) * FRAME
    wanted = 2.0 * np.sin(2 * math.pi * 10 * t)  # beyond the limit at its peaks
    out = _run(g, wanted)
    assert np.all(np.abs(out) <= 1.0 + 1e-12)
    assert np.all(np.abs(np.diff(out)) <= 200.0 * FRAME + 1e-12)
    gain = np.clip(t / 0.02, 0, 1)  # the fade in over fade_time
    np.testing.assert_allclose(out[40:], np.clip(wanted[40:], -1, 1), atol=1e-9)
    assert np.all(np.abs(out[:20]) <= np.abs(gain[:20] * wanted[:20]) + 1e-12)


def test_stale_input_ends_at_exactly_zero_within_watchdog_plus_fade() -> None:
    cfg = GuardConfig(limit=5.0, slew_rate=1e4, watchdog=0.01, fade_time=0.02)
    g = RippleGuard(cfg)
    out = _run(g, [0.5] * 300, fresh=lambda t: t < 0.1)  # inputs stop at 0.1 s
    t = np.arange(300) * FRAME
    assert out[int(0.1 / FRAME)] == pytest.approx(0.5)
    assert np.all(out[t >= 0.1 + cfg.stop_time + 1e-9] == 0.0)
    assert np.all(np.diff(out[(t > 0.1) & (t < 0.14)]) <= 1e-12)  # a fade, not a jump up


def test_nan_never_passes_and_is_faded_out() -> None:
    g = RippleGuard(GuardConfig(fade_time=0.01))
    out = _run(g, [0.3] * 50 + [math.nan] * 50 + [math.inf] * 10)
    assert np.all(np.isfinite(out))
    assert out[49] == pytest.approx(0.3)
    assert out[-1] == 0.0 and g.rejected == 60


def test_disable_and_enable_fade_and_shutdown_is_zero() -> None:
    g = RippleGuard(GuardConfig(fade_time=0.02))
    out = list(_run(g, [1.0] * 50))
    g.set_enabled(False)
    out += list(_run(g, [1.0] * 30, start=0.05))
    g.set_enabled(True)
    out += list(_run(g, [1.0] * 30, start=0.08))
    out = np.array(out)
    assert out[49] == pytest.approx(1.0)
    assert out[50 + 19] == pytest.approx(0.0, abs=1e-12)  # faded out in 0.02 s
    assert np.max(np.abs(np.diff(out))) <= FRAME / 0.02 + 1e-12  # never a step
    assert out[-1] == pytest.approx(1.0)
    assert g.zero() == 0.0 and g.output == 0.0


@pytest.mark.parametrize("bad", [dict(limit=0.0), dict(slew_rate=-1.0),
                                 dict(watchdog=math.nan), dict(fade_time=True),
                                 dict(limit=20.0, slew_rate=100.0, fade_time=0.02)])
def test_bad_guard_parameters_are_refused(bad: dict) -> None:
    with pytest.raises(ParameterError, match="drive parameter"):
        GuardConfig(**bad)
