"""The simulated rig: a ray-cast stereo rig on a verging mount, in air or behind a flat port.

It is the default camera source of vergecal and the ground truth of every accuracy test. See
``docs/simulator.md`` for the model.
"""

from hw.sim.capture import capture
from hw.sim.rig import RigDescription, RigError, load_rig
from hw.sim.scenes import Board
from hw.sim.simulator import SimError, SimRig

__all__ = ["Board", "RigDescription", "RigError", "SimError", "SimRig", "capture", "load_rig"]
