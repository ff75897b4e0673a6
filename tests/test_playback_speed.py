"""A playback speed that is NaN, ±inf, 0, negative or not a number never freezes playback."""

from __future__ import annotations

import math

import numpy as np
import pytest

from server.playback import SPEED_RANGE, Clock


@pytest.mark.parametrize(
    ("bad", "expect"),
    [
        (math.nan, 1.5),  # keeps the speed it had
        ("nan", 1.5),
        ("fast", 1.5),
        (None, 1.5),
        (math.inf, SPEED_RANGE[1]),
        (-math.inf, SPEED_RANGE[0]),
        (0.0, SPEED_RANGE[0]),
        (-3.0, SPEED_RANGE[0]),
    ],
)
def test_bad_speed_keeps_playing(bad, expect):
    c = Clock(np.arange(101) * 0.01)  # 0 .. 1 s
    c.speed = 1.5
    c.speed = bad  # type: ignore[assignment]
    assert c.speed == expect
    c.playing = True
    seen = set()
    for _ in range(40):
        c.tick(1 / 60)
        assert math.isfinite(c.t)
        seen.add(c.index)
    # 40 ticks of 1/60 s at >= 0.1x cover at least 0.066 s, i.e. several 10 ms frames
    assert len(seen) >= 5 and c.playing


def test_bad_wall_time_and_seek_do_not_poison_the_clock():
    c = Clock([0.0, 0.1, 0.2])
    c.playing = True
    assert c.tick(math.nan) is False and c.tick(-1.0) is False and c.t == 0.0
    c.seek_time(math.nan)
    assert c.t == 0.0
    c.seek_time(math.inf)
    assert c.index == 2
    with pytest.raises(ValueError, match="finite"):
        Clock([0.0, math.nan])
