"""Physics Discriminator of DexGrasp in MuJoCo."""
