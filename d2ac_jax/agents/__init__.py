"""Agents: one actor-critic code path with switches (d2ac, dsac, sac, sac_sdr)."""

from d2ac_jax.agents.actor_critic import Agent, AgentState, make_agent, make_update
from d2ac_jax.config import ALGORITHMS

__all__ = ["Agent", "AgentState", "make_agent", "make_update", "ALGORITHMS"]
