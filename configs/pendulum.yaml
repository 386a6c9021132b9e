# pendulum: the classic swing-up (d2ac_jax/envs/pendulum.py, as gym's Pendulum-v1), the
# task that learns on a 2-core CPU: the CPU seed sweep's example (README, "Training").
# Small networks and the larger learning rates of configs/quickstart.yaml; the layout
# keys (num_envs, updates_per_step, total_steps, log_every, eval_every,
# checkpoint_every) are CPU-sized already: d2ac_jax/layout.py leaves them be.
env: pendulum
algo: d2ac
obs_delay: none
action_delay: none
episode_length: 200
num_envs: 16
updates_per_step: 16
total_steps: 20000
buffer_size: 100000
batch_size: 256
warmup_steps: 2000
hidden: [64, 64]
critic_lr: 0.001
policy_lr: 0.001
alpha_lr: 0.0003
init_log_alpha: -2.0
eval_every: 2000
eval_episodes: 10
checkpoint_every: 10000
log_every: 1000
