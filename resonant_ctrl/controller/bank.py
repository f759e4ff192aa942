"""
Three joint controllers behind their gears, as the controller node runs them.

The motor-angle reference of joint ``i`` is ``N_i q_d,i`` and the measured motor angle
``N_i q_i``; each joint has its own plant, λ and voltage limit, and all share ω0, the sample
time, the discretisation method and the anti-windup scheme.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from resonant_ctrl.controller.design import design_resonant, ResonantDesign
from resonant_ctrl.controller.discrete import DiscreteController
from resonant_ctrl.controller.discretize import discretize
from resonant_ctrl.controller.plant import MotorPlant
from resonant_ctrl.controller.robustness import design_robustness, Robustness


@dataclass(frozen=True)
class JointTuning:
    """Plant and tuning of one joint."""

    K: float
    T: float
    gear_ratio: float
    lam: float
    voltage_limit: float


@dataclass(frozen=True)
class BankSettings:
    """Everything that defines the three controllers."""

    joints: tuple[JointTuning, ...]
    omega0: float
    ts: float
    method: str
    anti_windup: str


class ControllerBank:
    """
    The three discrete controllers, designed from :class:`BankSettings`.

    Raises
    ------
    ValueError
        If any joint's design or discretisation is invalid (the message names the joint).

    """

    def __init__(self, settings: BankSettings) -> None:
        """Design and discretise one controller per joint."""
        self.settings = settings
        self.designs: list[ResonantDesign] = []
        self.controllers: list[DiscreteController] = []
        for index, joint in enumerate(settings.joints, start=1):
            try:
                plant = MotorPlant(joint.K, joint.T, joint.gear_ratio)
                design = design_resonant(plant, joint.lam, settings.omega0)
                discrete = discretize(design, settings.ts, settings.method)
                controller = DiscreteController(discrete, joint.voltage_limit,
                                                settings.anti_windup)
            except ValueError as error:
                raise ValueError(f'joint{index}: {error}') from None
            self.designs.append(design)
            self.controllers.append(controller)
        self._gears = [joint.gear_ratio for joint in settings.joints]
        self.output = [0.0] * len(self.controllers)

    def update(self, setpoints: Sequence[float], positions: Sequence[float]) -> list[float]:
        """
        Run one cycle: joint setpoints and measured joint angles in, motor voltages out.

        The returned list is reused between calls.
        """
        out = self.output
        for i, (controller, gear) in enumerate(zip(self.controllers, self._gears)):
            out[i] = controller.step(gear * (setpoints[i] - positions[i]))
        return out

    def reset(self) -> None:
        """Zero every controller state."""
        for controller in self.controllers:
            controller.reset()
        self.output = [0.0] * len(self.controllers)

    def retuned(self, settings: BankSettings) -> ControllerBank:
        """
        Return a bank designed for ``settings`` that continues from this one's state.

        The section states are carried over, so the output continues without a jump apart
        from the change of the direct-feedthrough gain times the current error (bumpless in
        the usual sense: the jump is bounded by ``|Δb0| |e|``).
        """
        new = ControllerBank(settings)
        for old, fresh in zip(self.controllers, new.controllers):
            fresh.load_state(old.state())
        new.output = list(self.output)
        return new

    def robustness(self) -> list[Robustness]:
        """Return Ms, Mp, Mn of each joint's design."""
        return [design_robustness(design) for design in self.designs]
