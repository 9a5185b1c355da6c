"""End effectors of the simulated Panda, registered by name in :data:`HANDS` (``execution.hand``).

- ``suction``: the paper's compliant suction cup (the closed fingertips), holding by a force-limited
  constraint once it touches the surface;
- ``parallel-jaw``: the Panda's own two-finger hand, the one most Panda owners have. It opens around an
  antipodal grasp, closes with a set force and holds by friction alone (no constraint: an object that is
  not squeezed between the fingers falls, and a slip is measured, not prevented).

A hand decides the tool pose of a grasp, what must be free around it, how it takes hold under physics
and how it lets go; :class:`~dream2real.execution.pick_place.PickPlace` does the rest.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Protocol

import numpy as np

from dream2real.execution.planning import CollisionChecker, Held
from dream2real.registry import Registry

if TYPE_CHECKING:
    from dream2real.execution.grasp import GraspCandidate
    from dream2real.execution.pick_place import PickPlace

FINGER_LINKS = (9, 10)  # the Panda's left and right finger (closed, their tips are the suction cup)
MAX_OPENING = 0.04  # each finger's travel (m)
SPREAD = 0.012  # each finger's opening beyond half the grasp's width on the way in, unless the grasp sets one


def shift(T: np.ndarray, d: np.ndarray) -> np.ndarray:
    out = T.copy()
    out[:3, 3] = T[:3, 3] + d
    return out


class Hand(Protocol):
    planner: str  # the grasp planner it uses unless ``execution.grasp_planner`` names another
    what: str  # how the outcome messages name it

    def yaws(self, pp: PickPlace) -> list[float]: ...

    def opening(self, g: GraspCandidate, holding: bool) -> float:
        """Each finger's opening (m) on the way in (``holding`` False) or while holding."""
        ...

    def variants(self, g: GraspCandidate) -> list[GraspCandidate]:
        """Ways to open for grasp ``g``, best first (the same grasp, the hand set differently)."""
        ...

    def tool_poses(self, pp: PickPlace, g: GraspCandidate, yaw: float) -> list[tuple[np.ndarray, np.ndarray]]:
        """Ways to take grasp ``g``, best first: (tool pose at the grasp, where the tool is commanded there)."""
        ...

    def grasp_free(self, pp: PickPlace, q_grasp: np.ndarray, g: GraspCandidate, body: int) -> bool: ...

    def grip(self, pp: PickPlace, g: GraspCandidate) -> Held | None:
        """Take hold under physics at the grasp pose; None when nothing was caught."""
        ...

    def release(self, pp: PickPlace, g: GraspCandidate) -> None: ...

    def restore(self, pp: PickPlace, body: int) -> None:
        """After the hand has left the object: undo what holding it changed."""
        ...


HANDS: Registry[Hand] = Registry("hand")


@HANDS.register("suction")
class SuctionHand:
    """The closed fingertips as a compliant suction cup (the paper's end effector)."""

    planner = "suction"
    what = "suction cup"

    def yaws(self, pp: PickPlace) -> list[float]:
        return [float(y) for y in np.deg2rad(pp.cfg.yaws_deg)]  # the cup's roll is free

    def opening(self, g: GraspCandidate, holding: bool) -> float:
        return 0.0

    def variants(self, g: GraspCandidate) -> list[GraspCandidate]:
        return [g]

    def tool_poses(self, pp: PickPlace, g: GraspCandidate, yaw: float) -> list[tuple[np.ndarray, np.ndarray]]:
        a = g.approach / np.linalg.norm(g.approach)
        # the tool point stands off so that the fingertips (the cup) touch the surface point
        T_grasp = shift(g.tool_pose(yaw), -pp.cup_offset * a)
        return [(T_grasp, shift(T_grasp, pp.cfg.contact_offset * a))]

    def grasp_free(self, pp: PickPlace, q_grasp: np.ndarray, g: GraspCandidate, body: int) -> bool:
        # at the stand-off the fingertips are just short of the surface: nothing, the object included, may be hit
        if not CollisionChecker(pp.world, ignore_bodies={body}, margin=0.001, fingers=0.0).valid(q_grasp):
            return False
        # the compliant cup may press a few millimetres into the object (perceived surfaces are
        # a few mm off and the closed fingertips are wider than a point); the rigid hand may not
        return CollisionChecker(pp.world, margin=pp.cfg.cup_compliance, fingers=0.0).valid(q_grasp)

    def grip(self, pp: PickPlace, g: GraspCandidate) -> Held | None:
        body = pp.contact_body(g)
        return None if body is None else pp.attach(body)

    def release(self, pp: PickPlace, g: GraspCandidate) -> None:
        pp.detach()
        pp.step(24)

    def restore(self, pp: PickPlace, body: int) -> None:
        pp.restore_collisions(body)


@HANDS.register("parallel-jaw")
class ParallelJawHand:
    """The Panda's two fingers: open around the object, close with ``grip_force``, hold by friction."""

    planner = "antipodal"
    what = "fingers"

    def yaws(self, pp: PickPlace) -> list[float]:
        return [0.0, float(np.pi)]  # the closing axis is fixed by the grasp; the hand may be turned over

    @staticmethod
    def _spread(g: GraspCandidate) -> float:
        return SPREAD if g.spread is None else g.spread

    def opening(self, g: GraspCandidate, holding: bool) -> float:
        half = 0.5 * float(g.width or 0.0)
        return max(0.0, half - 0.002) if holding else min(MAX_OPENING, half + self._spread(g))

    def variants(self, g: GraspCandidate) -> list[GraspCandidate]:
        # wide open first: an object's side that no view saw is often wider than perceived (a banana's far side
        # measured 1.5 cm short), and fingers opened just past the perceived width run into it; opened only
        # that far where the wide-open fingers would touch a neighbour
        wide = MAX_OPENING - 0.5 * float(g.width or 0.0)
        return [replace(g, spread=wide), g] if wide > self._spread(g) + 0.003 else [g]

    def tool_poses(self, pp: PickPlace, g: GraspCandidate, yaw: float) -> list[tuple[np.ndarray, np.ndarray]]:
        # the tool point (between the finger pads, 1 cm short of their tips) at the grasp centre, or backed off
        # along the approach so that the fingertips clear what the object rests on (the contacts then nearer
        # the tips)
        T = g.tool_pose(yaw)
        a = g.approach / np.linalg.norm(g.approach)
        return [(Tb, Tb) for Tb in (shift(T, -d * a) for d in (0.0, 0.008, 0.014))]

    def grasp_free(self, pp: PickPlace, q_grasp: np.ndarray, g: GraspCandidate, body: int) -> bool:
        # the open fingers straddle the object: nothing, the object included, may be touched before they close
        return CollisionChecker(pp.world, margin=0.001, fingers=self.opening(g, False)).valid(q_grasp)

    def grip(self, pp: PickPlace, g: GraspCandidate) -> Held | None:
        pp.set_finger_target(0.0, pp.cfg.grip_force)
        last = pp.robot.fingers()
        for _ in range(40):  # close until the fingers stop (on the object, or shut), at most 1 s
            pp.step(6)
            now = pp.robot.fingers()
            if np.abs(now - last).max() < 2e-5:
                break
            last = now
        touched = [{c[2] for c in pp.p.getContactPoints(bodyA=pp.robot.body, linkIndexA=link,
                                                        physicsClientId=pp.cid) if c[9] > 0.0}
                   for link in FINGER_LINKS]
        both = (touched[0] & touched[1]) - {pp.robot.body, pp.world._table, pp.world._floor}
        if not both:
            self.release(pp, g)
            return None
        body = min(both)  # one body between both fingers (two would be a grasp of both: the first is measured)
        return Held(body, np.linalg.inv(pp.robot.tool_pose()) @ pp.body_pose(body))

    def release(self, pp: PickPlace, g: GraspCandidate) -> None:
        pp.set_finger_target(self.opening(g, False), pp.cfg.grip_force)
        for _ in range(20):
            pp.step(6)
            if pp.robot.fingers().min() >= self.opening(g, False) - 0.002:
                break

    def restore(self, pp: PickPlace, body: int) -> None:
        return None
