"""The one set of timing constants: the physics step and the controller's period.

The controller runs at 20 Hz; the simulated hand steps its physics at 2 ms, so one
control period (and one lockstep frame) is 25 physics steps.
"""

PHYSICS_STEP_S = 0.002
"""MuJoCo's time step, s."""
CONTROL_PERIOD_S = 0.05
"""The controller's period (20 Hz), and the lockstep sim's frame period, s."""
CONTROL_RATE_HZ = 1.0 / CONTROL_PERIOD_S
"""The controller's rate, Hz."""
STEPS_PER_PERIOD = round(CONTROL_PERIOD_S / PHYSICS_STEP_S)
"""Physics steps per control period (25)."""
