"""Training and evaluation data: procedural objects, rule-labelled ContactDB meshes, views."""
