"""The shipped ppo-batched policy (policy.npz), its card and learning curve (gridhvac train ppo-batched)."""
