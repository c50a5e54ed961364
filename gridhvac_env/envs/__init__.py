"""The environment facades over gridhvac_env.core: PettingZoo (parallel.py) and Gymnasium (gym.py)."""
