"""Physics Discriminator of DexGrasp in MuJoCo."""
from .validator import PhysicsValidator, validate_grasp_set  # noqa: F401
