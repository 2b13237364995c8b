"""Networks only: point-cloud encoders, the conditional denoiser and the pose normalizer."""
