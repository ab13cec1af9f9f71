"""NumPyro generative models: latent posture space, sensor dynamics, planning DBN, GP policy.

Models are plain generative functions holding ``numpyro.sample`` sites; they never run inference,
touch the simulator or do I/O (``npimitate.inference`` runs them).
"""
