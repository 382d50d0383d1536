"""LiPo battery sag for the plant: less thrust per command as the voltage drops. Pure Python.

Model (one lumped pack, state = charge drawn)
---------------------------------------------
* Open-circuit voltage per cell from the state of charge SOC in [0, 1], the fitted curve of
  Chen & Rincon-Mora, "Accurate electrical battery model capable of predicting runtime and
  I-V performance", IEEE Trans. Energy Conversion 21(2), 2006, eq. (4) (a Li-ion/LiPo cell):

      V_oc(SOC) = -1.031 exp(-35 SOC) + 3.685 + 0.2156 SOC - 0.1178 SOC^2 + 0.3201 SOC^3

  (4.10 V full, 3.68 V at 10 %); the pack has ``cells`` in series.
* Terminal voltage under load: V = V_oc - I R with R = ``internal_resistance_ohm`` (pack).
* Load: the rotors' power from momentum theory, P_i = T_i^1.5 / (FoM sqrt(2 rho A)) (ideal
  induced power over a figure of merit), electrical P = sum P_i / efficiency, I = P / V;
  V then solves V^2 - V_oc V + R P = 0 (the larger root).
* Thrust per command: at a fixed ESC duty the rotor speed scales with the voltage and the
  thrust with its square, so a rotor gives (V / V_ref)^2 of its rated thrust, V_ref =
  ``v_ref_per_cell`` x cells, the voltage the vehicle file's thrust_max_n refers to: 3.7 V
  per cell, the nominal pack voltage at which multirotor motor tables are usually quoted
  ("4S" = 14.8 V). A fresh pack under hover load gives ~7 % more, an empty one ~10 % less.
  This is what the flight controller sees as the battery sags (PX4's MC_BAT_SCALE_EN,
  which would compensate it, is off by default).

Numbers: ``capacity_mah`` 3300 and ``cells`` 4 are the paper's pack (section IV-A, "4S 3300
mAh LiPo"); ``internal_resistance_ohm`` 0.025 is an estimate for such a pack (about 6 mOhm
per cell, the range quoted for 35-45C 3.3 Ah hobby packs); the figure of merit 0.55 and the
motor+ESC efficiency 0.75 are typical of small multirotor propulsion (estimates, the paper
gives none). With these the hover at alpha = 0 reaches 3.5 V per cell under load after
about the paper's 200 s (test_realism checks it against the paper's 200.75 s).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Battery", "cell_ocv_v", "AIR_DENSITY_KGM3"]

AIR_DENSITY_KGM3 = 1.225   # ISA sea level


def cell_ocv_v(soc: float) -> float:
    """Open-circuit voltage of one cell at state of charge ``soc`` (Chen & Rincon-Mora 2006, eq. 4)."""
    s = min(max(float(soc), 0.0), 1.0)
    return -1.031 * math.exp(-35.0 * s) + 3.685 + 0.2156 * s - 0.1178 * s * s + 0.3201 * s ** 3


@dataclass
class Battery:
    """A LiPo pack (see the module docstring for the model and where its numbers come from).

    ``soc0`` is the state of charge at the start (1 = fully charged). Mutable: the plant
    draws charge from it each physics step (:meth:`draw`).
    """

    capacity_mah: float = 3300.0
    internal_resistance_ohm: float = 0.025
    cells: int = 4
    soc0: float = 1.0
    figure_of_merit: float = 0.55
    efficiency: float = 0.75
    v_ref_per_cell: float = 3.7

    def __post_init__(self):
        for name in ("capacity_mah", "figure_of_merit", "efficiency", "v_ref_per_cell"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"Battery.{name} must be a finite number > 0, got {getattr(self, name)!r}")
        r = float(self.internal_resistance_ohm)
        if not (math.isfinite(r) and r >= 0):
            raise ValueError(f"Battery.internal_resistance_ohm must be >= 0, got {self.internal_resistance_ohm!r}")
        if int(self.cells) != self.cells or self.cells < 1:
            raise ValueError(f"Battery.cells must be a positive integer, got {self.cells!r}")
        if not 0.0 <= float(self.soc0) <= 1.0:
            raise ValueError(f"Battery.soc0 must be in [0, 1], got {self.soc0!r}")
        if self.figure_of_merit > 1.0 or self.efficiency > 1.0:
            raise ValueError("Battery.figure_of_merit and efficiency must be <= 1")
        self.reset()

    def reset(self) -> None:
        self.charge_used_c = (1.0 - float(self.soc0)) * self.capacity_mah * 3.6
        self.voltage_v = self.ocv_v()
        self.current_a = 0.0

    @property
    def soc(self) -> float:
        return max(0.0, 1.0 - self.charge_used_c / (self.capacity_mah * 3.6))

    def ocv_v(self) -> float:
        """Pack open-circuit voltage now."""
        return self.cells * cell_ocv_v(self.soc)

    @property
    def v_ref(self) -> float:
        """The voltage of the vehicle file's thrust curve (pack nominal)."""
        return self.cells * float(self.v_ref_per_cell)

    def rotor_power_w(self, thrust_n: float, disc_area_m2: float) -> float:
        """Shaft power of one rotor at thrust T: T^1.5 / (FoM sqrt(2 rho A)) (momentum theory)."""
        t = max(float(thrust_n), 0.0)
        return t * math.sqrt(t) / (self.figure_of_merit * math.sqrt(2.0 * AIR_DENSITY_KGM3 * disc_area_m2))

    def terminal_voltage_v(self, electrical_power_w: float) -> float:
        """V with V = V_oc - R P / V (larger root); the OCV's half if the pack cannot give P."""
        voc = self.ocv_v()
        R = float(self.internal_resistance_ohm)
        if R == 0.0:
            return voc
        disc = voc * voc - 4.0 * R * max(electrical_power_w, 0.0)
        return 0.5 * (voc + math.sqrt(disc)) if disc > 0.0 else 0.5 * voc

    def draw(self, thrusts_n, disc_area_m2: float, dt_s: float) -> float:
        """Draw the rotors' current for ``dt_s``; return the thrust factor (V / V_ref)^2."""
        p = sum(self.rotor_power_w(t, disc_area_m2) for t in thrusts_n) / self.efficiency
        v = self.terminal_voltage_v(p)
        self.voltage_v = v
        self.current_a = p / v
        self.charge_used_c += self.current_a * dt_s
        return (v / self.v_ref) ** 2

    @property
    def cell_voltage_v(self) -> float:
        """Loaded voltage per cell (what a battery monitor compares with its empty voltage)."""
        return self.voltage_v / self.cells
