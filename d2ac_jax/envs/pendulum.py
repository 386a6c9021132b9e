"""Pendulum swing-up, the classic-control task of gym's ``Pendulum-v1``, in pure JAX.

Small enough to learn on a 2-core CPU in minutes, so it is the example of
the CPU seed sweep (README, "Training"). The dynamics and reward follow the
classic task (written here from its published equations, not copied):

    theta'' = 3 g / (2 l) sin(theta) + 3 / (m l^2) u,     u = max_torque * clip(action, -1, 1)
    reward  = -(angle(theta)^2 + 0.1 theta'^2 + 0.001 u^2)

integrated with semi-implicit Euler at ``dt = 0.05`` s, the angular speed
clipped to ``[-8, 8]`` rad/s. ``theta = 0`` is upright. The agent's action is
in ``[-1, 1]`` (our policies squash to that box) and scaled to the classic
torque range ``[-2, 2]``, so the returns are the classic ones: over a
200-step episode a random policy scores about -1200, a good swing-up about
-150. It never terminates: the time limit (``episode_length: 200`` in
``configs/pendulum.yaml``) ends the episode, as in the classic task.
Its physics is not MuJoCo's, but :meth:`PendulumEnv.view` poses a one-body
MuJoCo model by the angle, so ``python -m d2ac_jax.render`` can show it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import State

from d2ac_jax.envs.toy import ToyEnv

__all__ = ["PendulumEnv"]

# What the viewer draws: a pivot and a 1 m rod hinged about y at 1.2 m, pointing up at theta = 0.
_PIVOT_HEIGHT = 1.2
_VIEW_MJCF = f"""<mujoco model="pendulum"><worldbody>
<geom name="pivot" type="sphere" size="0.08" pos="0 0 {_PIVOT_HEIGHT}" rgba="0.3 0.3 0.3 1" contype="0" conaffinity="0"/>
<body name="pole" pos="0 0 {_PIVOT_HEIGHT}"><joint name="hinge" type="hinge" axis="0 1 0"/>
<geom name="rod" type="capsule" fromto="0 0 0 0 0 1" size="0.05" rgba="0.8 0.3 0.2 1" contype="0" conaffinity="0"/>
</body></worldbody></mujoco>"""


class PendulumEnv(ToyEnv):
    """A torque-limited pendulum to swing up and hold upright.

    Observation ``[cos theta, sin theta, theta_dot]`` (rad/s), action
    ``[1]`` in ``[-1, 1]`` (fraction of ``max_torque``). ``pipeline_state``
    is ``[theta, theta_dot]`` (rad, rad/s), the true undelayed state.
    """

    _obs_size, _action_size = 3, 1

    def __init__(self, max_speed: float = 8.0, max_torque: float = 2.0, dt: float = 0.05, g: float = 10.0,
                 m: float = 1.0, l: float = 1.0):
        self.max_speed, self.max_torque, self.dt = max_speed, max_torque, dt
        self.g, self.m, self.l = g, m, l

    @staticmethod
    def _obs(s: jax.Array) -> jax.Array:
        return jnp.stack([jnp.cos(s[0]), jnp.sin(s[0]), s[1]])

    def reset(self, rng: jax.Array) -> State:
        # The classic start: anywhere on the circle, slowly turning.
        s = jax.random.uniform(rng, (2,), minval=jnp.array([-jnp.pi, -1.0]), maxval=jnp.array([jnp.pi, 1.0]))
        return State(pipeline_state=s, obs=self._obs(s), reward=jnp.zeros(()), done=jnp.zeros(()))

    def view(self, states) -> tuple:
        """``(system, frames)`` for ``brax.io.html.render``: the rod posed by ``states`` ``[T, 2]`` (theta, speed).

        Each frame has ``x``, a ``brax.base.Transform`` of the one body
        (``pos`` ``[1, 3]`` m, ``rot`` ``[1, 4]`` quaternion w, x, y, z: theta about y).
        """
        import types

        import numpy as np
        from brax.base import Transform
        from brax.io import mjcf

        system = mjcf.loads(_VIEW_MJCF).tree_replace({"opt.timestep": self.dt})  # plays in real time
        theta = np.asarray(states)[:, 0]
        pos = np.array([[0.0, 0.0, _PIVOT_HEIGHT]])
        frames = [types.SimpleNamespace(x=Transform(pos=pos, rot=np.array([[np.cos(a / 2), 0.0, np.sin(a / 2), 0.0]])))
                  for a in theta]
        return system, frames

    def step(self, state: State, action: jax.Array) -> State:
        theta, speed = state.pipeline_state[0], state.pipeline_state[1]
        u = self.max_torque * jnp.clip(jnp.asarray(action, jnp.float32)[0], -1.0, 1.0)
        angle = jnp.mod(theta + jnp.pi, 2.0 * jnp.pi) - jnp.pi  # in [-pi, pi): distance from upright
        reward = -(angle ** 2 + 0.1 * speed ** 2 + 0.001 * u ** 2)
        accel = 3.0 * self.g / (2.0 * self.l) * jnp.sin(theta) + 3.0 / (self.m * self.l ** 2) * u
        speed = jnp.clip(speed + accel * self.dt, -self.max_speed, self.max_speed)
        s = jnp.stack([theta + speed * self.dt, speed])
        return state.replace(pipeline_state=s, obs=self._obs(s), reward=reward)
