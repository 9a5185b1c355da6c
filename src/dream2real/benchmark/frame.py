"""The benchmark's egocentric frame convention: what "left", "in front of" and so on mean.

The robot stands at the scene's -x side, looking toward +x (world frame: z up, table top
at z = 0). From the robot's point of view:

- *left* is +y and *right* is -y;
- *in front of* (toward the robot) is -x and *behind* (away from the robot) is +x.

Instruction generators word goals with this convention and the success regions of
:mod:`dream2real.benchmark.predicates` judge them with it, so the two always agree.
"""

from __future__ import annotations

# unit x-y direction of each egocentric relation word, in the world frame
DIRECTIONS: dict[str, tuple[int, int]] = {"left": (0, 1), "right": (0, -1), "front": (-1, 0), "behind": (1, 0)}
