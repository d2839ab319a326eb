"""Delay compensation separates: with 40 ms of link latency each way the compensated flight keeps the
formation, the uncompensated one does not (docs/fly.md, "Delay compensation").

The paper spiral in lockstep, disturbance from 6 s, flown to mission t = 8 s and then cancelled (the
errors after that are the abort's).  Without compensation (or with the measured age forced to 0)
the leader's error is ~0.10 m and the followers lose their slots (metres); with it 0.04 / 0.06 m.
"""

from __future__ import annotations

import asyncio

import numpy as np
import pytest
from companion_helpers import lockstep_flight, short_paper_mission

from autopilot.companion.runner import FlyOptions
from autopilot.mission import load_mission

pytestmark = [pytest.mark.asyncio, pytest.mark.timeout(90)]

LATENCY_S = 0.040  # one way, both directions
ONSET_S, UNTIL_S = 6.0, 8.0
MAX_ERROR_M = {"leader": 0.06, "f1": 0.10, "f2": 0.10}  # compensated: 0.042 / 0.063 / 0.063


async def test_with_40_ms_latency_delay_compensation_keeps_the_tracking_error_small(tmp_path) -> None:
    mission = load_mission(short_paper_mission(tmp_path, duration_s=UNTIL_S + 4.0, onset_s=ONSET_S, report_s=UNTIL_S))
    options = FlyOptions(gains="tuned", delay_compensation=True)
    async with lockstep_flight(mission, tmp_path, options, latency_s=LATENCY_S) as (companion, _):
        flight = asyncio.create_task(companion.fly())
        await companion.wait_until(lambda: (companion.mission_time or 0.0) >= UNTIL_S, 60.0, "mission t = 8 s")
        flight.cancel()
        with pytest.raises(asyncio.CancelledError):
            await asyncio.wait_for(flight, 60.0)
        result = companion.result()
    assert result.delay_compensation
    assert result.link["leader"]["telemetry_age_ms"] == pytest.approx(LATENCY_S * 1e3, abs=2.0)
    errors = {}
    for trace in result.traces:
        window = (trace.t >= ONSET_S) & (trace.t <= UNTIL_S)
        assert np.count_nonzero(window) > 100  # 2 s on the 100 Hz grid
        errors[trace.name] = float(np.max(trace.error_xy[window]))
    for name, bound in MAX_ERROR_M.items():
        assert errors[name] <= bound, errors
