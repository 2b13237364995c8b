"""MultiDex-style grasp synthesis and the DexGrasp grasp dataset."""
