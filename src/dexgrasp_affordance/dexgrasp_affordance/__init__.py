"""Open-vocabulary affordance segmentation of object point clouds (OpenAD-style)."""
