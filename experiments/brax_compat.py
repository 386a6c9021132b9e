"""Compatibility shim so brax 0.14.2's trainers run on JAX >= 0.10 (benchmarks only).

brax's trainers call ``jax.device_put_replicated``, which JAX 0.10 removed
(google/brax#671). This restores it for the comparison in ``bench.py``; the
package itself never calls brax's trainers.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec


def device_put_replicated(x, devices):
    """A leading axis of ``len(devices)`` copies, one per device (what pmap expects)."""
    devices = list(devices)
    sharding = NamedSharding(Mesh(np.asarray(devices), ("replica",)), PartitionSpec("replica"))
    return jax.tree.map(lambda a: jax.device_put(jnp.broadcast_to(a, (len(devices),) + jnp.shape(a)), sharding), x)


def install() -> None:
    if not hasattr(jax, "device_put_replicated"):
        jax.device_put_replicated = device_put_replicated
