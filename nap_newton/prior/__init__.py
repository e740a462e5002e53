"""Learned motion models in pure torch (no simulator, task or rsl-rl): the latent action model (latent.py); the
diffusion prior builds on it."""
