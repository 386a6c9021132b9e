# `make train`: a short job that learns on a 2-core CPU: 35-36 s as a whole process on 2 idle
# cores of an AMD EPYC (JAX 0.11.2, 2026-12-24; more on shared cores), the eval return of
# its 2 seeds going from about -54 (random) to about -9.
# The point env (d2ac_jax/envs/toy.py) with the official gamma observation delay.
env: point
algo: d2ac
obs_delay: gamma
episode_length: 50
num_envs: 8
num_seeds: 2
total_steps: 40000
warmup_steps: 1000
buffer_size: 100000
batch_size: 128
hidden: [64, 64]
critic_lr: 0.001
policy_lr: 0.001
init_log_alpha: -2.0
log_every: 4000
eval_every: 8000
eval_episodes: 10
checkpoint_every: 20000
