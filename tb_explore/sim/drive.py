"""The wheel motors of the differential drive: velocity targets, ramped over a time.

A new command does not reach the motors in one physics step: the targets move in a
straight line from the ones the motors have now to the new ones over ``ramp_steps``
physics steps (``sim.wheel_ramp`` seconds), one increment before each step. That models
a drive whose wheels cannot change speed at once, whichever axis or caller asks for the
change (a brake, a start, a new turn, the bumper stop). :meth:`send` sets targets at once
(the motors' state at the start).
"""

from __future__ import annotations

from tb_explore.sim.pybullet_gateway import pybullet

Targets = tuple[float, float]  # [rad/s] (left, right) wheel speeds


class WheelDrive:
    """Velocity-controlled wheel joints of one body, commanded by (v, w) and ramped."""

    def __init__(
        self,
        client: int,
        body: int,
        wheels: list[int],
        wheel_radius: float,
        wheel_separation: float,
        max_force: float,
        ramp_steps: int,
    ) -> None:
        """``wheels``: the joint indices (left, right); ``wheel_radius`` and
        ``wheel_separation`` [m]; ``max_force`` [N m] the motors' torque limit;
        ``ramp_steps`` physics steps a change of target takes (<= 1: at once)."""
        self._client = client
        self._body = body
        self._wheels = list(wheels)
        self._radius = float(wheel_radius)
        self._separation = float(wheel_separation)
        self._force = float(max_force)
        self._steps = int(ramp_steps)
        self.target: Targets = (0.0, 0.0)  # [rad/s] where the ramp is heading
        self.sent: Targets = (0.0, 0.0)  # [rad/s] the targets the motors have now
        self._from: Targets = (0.0, 0.0)  # [rad/s] the targets at the ramp's start
        self._left = 0  # [steps] of the ramp still to send

    @property
    def ramping(self) -> bool:
        """True while a ramp still has targets to send."""
        return self._left > 0

    def command(self, v: float, w: float) -> None:
        """New wheel targets for (v [m/s], w [rad/s]), ramped from the motors' present
        targets. The same targets again change nothing."""
        half = w * self._separation / 2.0
        target = ((v - half) / self._radius, (v + half) / self._radius)
        if target == self.target:
            return
        self.target = target
        if self._steps <= 1:
            self.send(target)
        else:
            self._from = self.sent
            self._left = self._steps

    def run_ramp(self, n: int) -> int:
        """Take up to ``n`` physics steps along the ramp, each after sending the ramp's next
        targets (step ``i`` of ``s``: ``a + (b - a) * (i / s)``, ``b`` at the last); return
        how many of the ``n`` steps are left. The targets go to the motors as :meth:`send`
        sends them."""
        steps = self._steps
        left = self._left
        (a0, a1), (b0, b1) = self._from, self.target
        d0, d1 = b0 - a0, b1 - a1
        forces = [self._force, self._force]
        control = pybullet.setJointMotorControlArray
        step = pybullet.stepSimulation
        body, wheels, mode, c = self._body, self._wheels, pybullet.VELOCITY_CONTROL, self._client
        t0, t1 = self.sent
        while left > 0 and n > 0:
            left -= 1
            if left == 0:
                t0, t1 = b0, b1
            else:
                k = (steps - left) / steps
                t0, t1 = a0 + d0 * k, a1 + d1 * k
            control(body, wheels, mode, targetVelocities=[t0, t1], forces=forces, physicsClientId=c)
            step(c)
            n -= 1
        self._left = left
        self.sent = (float(t0), float(t1))
        return n

    def send(self, target: Targets) -> None:
        """Set the motors' target speeds (left, right) [rad/s] as they are (no ramp); a ramp
        in progress ends."""
        self.target = self.sent = (float(target[0]), float(target[1]))
        self._left = 0
        pybullet.setJointMotorControlArray(
            self._body,
            self._wheels,
            pybullet.VELOCITY_CONTROL,
            targetVelocities=list(target),
            forces=[self._force, self._force],
            physicsClientId=self._client,
        )
