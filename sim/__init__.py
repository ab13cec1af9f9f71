"""MuJoCo side: the HOAP-2-class humanoid, the lift task, sensors, rollouts, mocap import.

Knows nothing about NumPyro.
"""
