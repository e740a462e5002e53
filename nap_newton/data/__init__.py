"""Data generation that runs the simulator (the state-latent dataset collector); the formats live in prior/."""
