"""A simple battery: current from the load, charge counted, voltage from a linear open-circuit curve.

current = idle + full_load * load^1.5 (rotor power grows as thrust^1.5 by momentum theory; the
rover's load is its reference speed), voltage = cells * (empty + (full - empty) * charge) - R i.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class BatterySpec:
    cells: int
    capacity_mah: float
    idle_current_a: float  # avionics, motors off
    full_load_current_a: float  # at load 1 (maximum thrust)
    full_cell_v: float = 4.2
    empty_cell_v: float = 3.5
    internal_resistance_ohm: float = 0.03


QUAD_BATTERY = BatterySpec(cells=3, capacity_mah=2200.0, idle_current_a=0.4, full_load_current_a=30.0)
ROVER_BATTERY = BatterySpec(cells=3, capacity_mah=7000.0, idle_current_a=0.5, full_load_current_a=6.0)


class Battery:
    def __init__(self, spec: BatterySpec) -> None:
        self.spec = spec
        self.consumed_mah = 0.0
        self.energy_j = 0.0
        self.current_a = spec.idle_current_a

    def update(self, dt: float, load: float, powered: bool) -> None:
        """Discharge over ``dt`` seconds at ``load`` in [0, 1]; unpowered motors draw only the idle current."""
        spec = self.spec
        self.current_a = spec.idle_current_a + (spec.full_load_current_a * max(load, 0.0) ** 1.5 if powered else 0.0)
        self.consumed_mah = min(self.consumed_mah + self.current_a * dt / 3.6, spec.capacity_mah)
        self.energy_j += self.voltage_v * self.current_a * dt

    @property
    def remaining(self) -> float:
        """State of charge in [0, 1]."""
        return 1.0 - self.consumed_mah / self.spec.capacity_mah

    @property
    def cell_voltage_v(self) -> float:
        spec = self.spec
        open_circuit = spec.empty_cell_v + (spec.full_cell_v - spec.empty_cell_v) * self.remaining
        return open_circuit - spec.internal_resistance_ohm * self.current_a

    @property
    def voltage_v(self) -> float:
        return self.spec.cells * self.cell_voltage_v

    @property
    def time_remaining_s(self) -> float:
        return (self.spec.capacity_mah - self.consumed_mah) * 3.6 / self.current_a
