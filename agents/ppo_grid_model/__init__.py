"""The shipped ``ppo-grid`` model (PPO on the ``load_step`` grid reward) and its card."""
