"""
The tracking loop without ROS: one core per node, shared by the nodes and the closed loop.

- :mod:`~resonant_ctrl.loop.reference`: the trajectory node's reference scheduler.
- :mod:`~resonant_ctrl.loop.ik`: the ik node's setpoints (IK, branch, velocity) and tip errors.
- :mod:`~resonant_ctrl.loop.control`: the controller node's core (design and ω0, the cycle,
  the safe outputs, the diagnostics' level), on :mod:`~resonant_ctrl.loop.inputs` (lockstep
  pairing, realtime input watch).
- :mod:`~resonant_ctrl.loop.plant`: the motor simulator's stepping, lockstep and wall clock.

Each is driven by the contents of the messages and a clock passed in, and returns what to
publish; the nodes convert messages and publish, and :func:`resonant_ctrl.loop.closed_loop.
simulate` composes the same objects, so the graph and its oracle agree by construction.
"""
