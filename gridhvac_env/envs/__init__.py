"""The environment facades over gridhvac_env.sim.core: PettingZoo (parallel.py) and Gymnasium (gym.py)."""
