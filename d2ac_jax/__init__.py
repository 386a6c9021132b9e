"""d2ac-jax: reinforcement learning under random delays (D2AC), in JAX end to end."""

__version__ = "0.1.0"
