"""The arm's scene from the sim (`GetArena`'s ArmScene): read at start-up and again at each new episode."""

from __future__ import annotations

from cerebra.common.arm import Scene, box_from_proto
from cerebra.v1 import sim_pb2

from .armsafety import SceneError


def _vec(v: sim_pb2.Vec3) -> tuple[float, float, float]:
    return (float(v.x), float(v.y), float(v.z))


def scene_from_arena(arena: sim_pb2.Arena) -> Scene:
    """The Scene of an Arena; SceneError when the sim sent none (it cannot tell the arm where the table is)."""
    if not arena.HasField("arm_scene"):
        raise SceneError(f"the sim sent no arm scene for scenario {arena.scenario!r}: the layer cannot guard a scene "
                         "it does not know")
    s = arena.arm_scene
    return Scene(tuple(box_from_proto(b) for b in s.supports), box_from_proto(s.workspace), _vec(s.robot_base))
