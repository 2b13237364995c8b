"""MultiHandDiffuser (paper Sec. 3.2): one diffusion model that samples grasps for the five MultiDex hands."""
