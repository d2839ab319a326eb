"""The live view renders every unit label, the report's error quantity in mm and a whole-flight progress."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from rich.console import Console

from autopilot.companion.flight_phase import FlightPhase
from autopilot.companion.live import LiveView, flight_progress
from autopilot.control.loop import M_N, M_POS


def _companion(phase: FlightPhase, mission_time: float | None):
    meas = np.zeros((2, M_N))
    meas[:, M_POS + 2] = -5.0  # 5 m up (NED)
    errors = {"leader": 0.0123, "f1": 0.0456}
    vehicle = SimpleNamespace(stats=SimpleNamespace(loss_ratio=0.02), mode="OFFBOARD", armed=True,
                              round_trip_s=0.004)
    crafts = [SimpleNamespace(name=n, index=i, status=SimpleNamespace(value="ok"), vehicle=vehicle,
                              measurement_age_s=0.012) for i, n in enumerate(errors)]
    return SimpleNamespace(mission=SimpleNamespace(name="hover-pair", duration_s=20.0), phase=phase,
                           mission_time=mission_time, crafts=crafts, meas=meas,
                           position_error=lambda craft: errors[craft.name])


def _render(phase: FlightPhase, mission_time: float | None) -> str:
    console = Console(record=True, width=200)
    view = LiveView(_companion(phase, mission_time), console)  # type: ignore[arg-type]
    console.print(view.render())
    return console.export_text()


def test_the_live_view_shows_every_unit_the_error_in_mm_altitude_phase_and_mission_time() -> None:
    text = _render(FlightPhase.MISSION, 10.0)
    for unit_label in ("|e_xy| measured [mm]", "alt [m]", "age [ms]", "rtt [ms]", "loss [%]"):
        assert unit_label in text, text
    assert "12.3" in text and "45.6" in text  # mm, as the report
    assert "5.0" in text  # altitude
    assert "phase mission" in text
    assert "mission 10.0 / 20 s" in text
    assert "% of the flight" in text


def test_the_progress_covers_the_whole_flight() -> None:
    assert flight_progress(FlightPhase.CONNECT, None, 20.0) == 0.0
    approach = flight_progress(FlightPhase.APPROACH, None, 20.0)
    assert 0.0 < approach < flight_progress(FlightPhase.MISSION, 0.0, 20.0) + 1e-12
    half = flight_progress(FlightPhase.MISSION, 10.0, 20.0)
    assert flight_progress(FlightPhase.MISSION, 0.0, 20.0) < half < flight_progress(FlightPhase.STOP, None, 20.0)
    assert flight_progress(FlightPhase.STOP, None, 20.0) < flight_progress(FlightPhase.LAND, None, 20.0) < 1.0
    assert flight_progress(FlightPhase.DONE, None, 20.0) == 1.0
    assert "phase connect" in _render(FlightPhase.CONNECT, None)


def test_a_cold_start_says_the_kernels_are_compiling(monkeypatch) -> None:
    import autopilot.companion.live as live

    monkeypatch.setattr(live, "needs_compile", lambda: True)
    console = Console(record=True, width=200)
    LiveView(_companion(FlightPhase.CONNECT, None), console)  # type: ignore[arg-type]
    assert "compiling kernels (first run only)" in console.export_text()


def test_the_live_error_compares_the_sample_with_the_reference_at_the_samples_time() -> None:
    """A vehicle exactly on a moving reference, seen through a 40 ms old sample, shows ~0 error (not v·age)."""
    from autopilot.companion.runner import Companion
    from autopilot.control.formation import REF_ACC, REF_N, REF_POS, REF_VEL

    omega, radius, t, age = 0.5, 4.0, 3.0, 0.040  # a 2 m/s circle

    def on_circle(time: float) -> np.ndarray:
        return radius * np.array([np.cos(omega * time), np.sin(omega * time)])

    ref = np.zeros((1, REF_N))
    ref[0, REF_POS:REF_POS + 2] = on_circle(t)
    ref[0, REF_VEL:REF_VEL + 2] = radius * omega * np.array([-np.sin(omega * t), np.cos(omega * t)])
    ref[0, REF_ACC:REF_ACC + 2] = -omega**2 * on_circle(t)
    meas = np.zeros((1, M_N))
    meas[0, M_POS:M_POS + 2] = on_circle(t - age)  # where the vehicle was when the sample was taken
    companion = SimpleNamespace(loop=SimpleNamespace(cur_ref=ref), meas=meas)
    craft = SimpleNamespace(index=0, measurement_age_s=age)
    error = Companion.position_error(companion, craft)  # type: ignore[arg-type]
    naive = float(np.hypot(*(meas[0, M_POS:M_POS + 2] - ref[0, REF_POS:REF_POS + 2])))
    assert naive > 0.07  # v·age = 80 mm: what the old live view showed
    assert error < 1e-4  # third-order remainder: r·ω³·age³/6 ≈ 5e-6 m


def test_fly_s_link_table_renders_its_units() -> None:
    from autopilot.companion.cli import _link_table

    links = {"leader": {"status": "done", "telemetry_age_ms": 1.4, "round_trip_ms": 2.0, "loss_ratio": 0.012,
                        "rx_messages": 100}}
    console = Console(record=True, width=200)
    console.print(_link_table(links))
    text = console.export_text()
    for unit_label in ("telemetry age [ms]", "rtt [ms]", "loss [%]"):
        assert unit_label in text, text
    assert "1.2" in text  # the loss in percent
