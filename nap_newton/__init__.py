"""nap-newton: NaP-Control on NVIDIA Newton/Warp with rsl-rl PPO."""

__version__ = "0.1.0"
