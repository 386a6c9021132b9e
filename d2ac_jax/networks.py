"""Flax networks: tanh-Gaussian policy and (Gaussian) critic ensembles.

Shapes: ``obs`` is ``[..., obs_dim]``, ``action`` ``[..., act_dim]`` in
``[-1, 1]``; leading batch dimensions are free.

``dtype`` is the compute dtype of the dense layers (``None``: float32, as the
parameters). Parameters stay float32 whatever it is, so a bfloat16 twin of a
network applies the same parameters; outputs are always float32.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

__all__ = ["ACTIVATIONS", "MLP", "TanhGaussianPolicy", "CriticEnsemble", "sample_tanh_gaussian",
           "tanh_gaussian_log_prob"]

ACTIVATIONS: dict[str, Callable[[jax.Array], jax.Array]] = {
    "gelu": nn.gelu,
    "relu": nn.relu,
    "silu": nn.silu,
    "tanh": nn.tanh,
    "elu": nn.elu,
}
LOG_STD_MIN, LOG_STD_MAX = -20.0, 0.5  # the official clamp
MIN_CRITIC_STD = 1e-6  # keeps softplus(x) strictly positive in float32


class MLP(nn.Module):
    hidden: Sequence[int]
    out: int
    activation: str = "gelu"
    dtype: Any = None

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        act = ACTIVATIONS[self.activation]
        for width in self.hidden:
            x = act(nn.Dense(width, dtype=self.dtype)(x))
        return nn.Dense(self.out, dtype=self.dtype)(x).astype(jnp.float32)


class TanhGaussianPolicy(nn.Module):
    """Returns ``(mean, log_std)`` of the pre-tanh Gaussian, each ``[..., act_dim]``."""

    action_size: int
    hidden: Sequence[int] = (256, 256, 256)
    activation: str = "gelu"
    dtype: Any = None

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        out = MLP(self.hidden, 2 * self.action_size, self.activation, self.dtype)(obs)
        mean, log_std = jnp.split(out, 2, axis=-1)
        return mean, jnp.clip(log_std, LOG_STD_MIN, LOG_STD_MAX)


def tanh_gaussian_log_prob(pre_tanh: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """log pi(tanh(u)) for pre-tanh sample ``u``, summed over action dims -> ``[...]``."""
    gauss = -0.5 * ((pre_tanh - mean) / jnp.exp(log_std)) ** 2 - log_std - 0.5 * jnp.log(2.0 * jnp.pi)
    # log|d tanh(u)/du| = log(1 - tanh(u)^2), written stably.
    log_det = 2.0 * (jnp.log(2.0) - pre_tanh - jax.nn.softplus(-2.0 * pre_tanh))
    return jnp.sum(gauss - log_det, axis=-1)


def sample_tanh_gaussian(key: jax.Array, mean: jax.Array, log_std: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Reparameterised sample: ``(action in (-1, 1), log_prob [...])``."""
    u = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape, mean.dtype)
    return jnp.tanh(u), tanh_gaussian_log_prob(u, mean, log_std)


class _Critic(nn.Module):
    hidden: Sequence[int]
    activation: str
    distributional: bool
    dtype: Any = None

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> tuple[jax.Array, jax.Array]:
        x = jnp.concatenate([obs, action], axis=-1)
        out = MLP(self.hidden, 2 if self.distributional else 1, self.activation, self.dtype)(x)
        mean = out[..., 0]
        if self.distributional:
            std = jax.nn.softplus(out[..., 1]) + MIN_CRITIC_STD
        else:
            std = jnp.zeros_like(mean)
        return mean, std


class CriticEnsemble(nn.Module):
    """``num_critics`` independent critics evaluated as one vmapped network.

    Returns ``(mean, std)``, each ``[num_critics, ...]``. A distributional
    critic's std comes through softplus (> 0); an expected-value critic
    returns std = 0.
    """

    num_critics: int = 1
    hidden: Sequence[int] = (256, 256, 256)
    activation: str = "gelu"
    distributional: bool = True
    dtype: Any = None

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> tuple[jax.Array, jax.Array]:
        ensemble = nn.vmap(
            _Critic,
            variable_axes={"params": 0},
            split_rngs={"params": True},
            in_axes=None,
            out_axes=0,
            axis_size=self.num_critics,
        )
        return ensemble(self.hidden, self.activation, self.distributional, self.dtype, name="critics")(obs, action)
