"""ConvexPieces, the object's collision model as the simulation workers receive it.

Its own module, with numpy only, so that a worker process unpickling the pieces imports MuJoCo and numpy and
not the decomposition's stack (Open3D, CoACD, trimesh, torch): each worker then starts faster and holds
less memory.
"""
from dataclasses import dataclass


@dataclass
class ConvexPieces:
    """Convex pieces (vertices (V, 3), faces (F, 3)) of one object, in the object's frame, and their hash."""

    vertices: list
    faces: list
    mesh_hash: str

    def __len__(self) -> int:
        """Return the number of pieces."""
        return len(self.vertices)
