"""Batched torch geometry: rotations and forward kinematics. Knows nothing of the humanoid or the simulator."""
