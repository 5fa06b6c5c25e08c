"""What a Foxglove client keeps of the view's ``/scene`` and ``/tf``, for the tests.

The viewer sends deltas between keyframes (:mod:`viewer.scene`), so what a client shows
is what it folded in so far: each ``SceneUpdate``'s deletions, then its entities (as
Foxglove applies them), and each frame's newest transform. Messages are the decoded
protobuf ones (``foxglove-schemas-protobuf``: what a client, a test or an MCAP reader
gets).
"""

from __future__ import annotations

import numpy as np

WORLD = "world"
ALL = 1  # SceneEntityDeletionType.ALL


class ClientScene:
    """The entities by id and the transforms by child frame, folded from messages."""

    def __init__(self) -> None:
        self.entities: dict[str, object] = {}
        self.transforms: dict[str, object] = {}

    def apply_scene(self, update) -> None:
        """Fold in one ``foxglove.SceneUpdate``: its deletions first, then its entities."""
        for deletion in update.deletions:
            if deletion.type == ALL:
                self.entities.clear()
            else:
                self.entities.pop(deletion.id, None)
        for entity in update.entities:
            self.entities[entity.id] = entity

    def apply_transforms(self, message) -> None:
        """Fold in one ``foxglove.FrameTransforms`` (each frame's newest transform wins)."""
        for transform in message.transforms:
            self.transforms[transform.child_frame_id] = transform

    def robots(self) -> dict[int, tuple[dict, object]]:
        """The body entities ``robot/<id>``: id -> (metadata, entity)."""
        robots = {}
        for name, entity in self.entities.items():
            parts = name.split("/")
            if len(parts) == 2 and parts[0] == "robot":
                robots[int(parts[1])] = ({p.key: p.value for p in entity.metadata}, entity)
        return robots

    def to_world(self, entity, points) -> np.ndarray:
        """Points (a protobuf ``Vector3``/``Point3`` or a list of them) of ``entity``'s
        frame in the ``world`` frame, shape (n, 3): the newest transforms of its frame and
        of each parent up to ``world`` applied."""
        single = hasattr(points, "x")
        xyz = np.array([[p.x, p.y, p.z] for p in ([points] if single else points)], dtype=float)
        frame = entity.frame_id
        for _ in range(len(self.transforms) + 1):
            if frame == WORLD:
                return xyz[0] if single else xyz
            transform = self.transforms[frame]
            xyz = rotate(transform.rotation, xyz) + np.array(
                [transform.translation.x, transform.translation.y, transform.translation.z]
            )
            frame = transform.parent_frame_id
        raise AssertionError(f"the frames of {entity.frame_id} form a cycle")

    def has_frame(self, frame: str) -> bool:
        """Whether ``frame`` reaches ``world`` through the transforms received."""
        for _ in range(len(self.transforms) + 1):
            if frame == WORLD:
                return True
            if frame not in self.transforms:
                return False
            frame = self.transforms[frame].parent_frame_id
        return False

    def snapshot(self) -> dict[str, bytes]:
        """Every entity, serialised (two clients show the same scene iff these are equal)."""
        return {
            name: entity.SerializeToString(deterministic=True)
            for name, entity in self.entities.items()
        }


def rotate(q, xyz: np.ndarray) -> np.ndarray:
    """Points (n, 3) turned by the unit quaternion ``q`` (a protobuf ``Quaternion``)."""
    u = np.array([q.x, q.y, q.z])
    t = 2 * np.cross(u, xyz)
    return xyz + q.w * t + np.cross(u, t)


def yaw_of(q) -> float:
    """The rotation about z of a yaw-only quaternion, radians."""
    return 2 * float(np.arctan2(q.z, q.w))
