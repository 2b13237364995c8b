"""Hand models, kinematics, objects and message conversions shared by all DexGrasp nodes."""
