# reacher: the official D2AC hyperparameters (shared/paper/official-implementation.md).
# 1e6 updates at 20 env steps per update (2e7 env steps), as the official
# 1e6 iterations x sample_batch_size 20; here spread over 4096 parallel envs
# with 204 updates per vector step (20.08 env steps per update) so one GPU runs
# it in minutes: a vector step costs about the same at 2560 and 4096 envs
# (docs/BENCHMARKS.md, paper-scale run, hopper). On a CPU,
# lower num_envs/updates_per_step together (e.g. --num-envs 20 --set updates_per_step=1),
# and log_every with them (e.g. --set log_every=4000): it is the chunk the total rounds up to.
# Layout copied from hopper, unmeasured on reacher: the timings above (docs/BENCHMARKS.md,
# bench_env.py) are hopper's; none of reacher has been taken (issue #59). The learner keys
# are hopper's, one set for all tasks (tests/test_paper_table.py checks they match).
# episode_length 50: Gymnasium Reacher-v4's time limit (the paper's task; hopper's is 1000).
env: reacher
algo: d2ac
obs_delay: none
action_delay: none
episode_length: 50
backend: mjx
num_envs: 4096
updates_per_step: 204
total_steps: 20000000
buffer_size: 1000000
batch_size: 256
warmup_steps: 10000
hidden: [256, 256, 256]
activation: gelu
critic_lr: 0.0001
policy_lr: 0.0001
alpha_lr: 0.0003
gamma: 0.99
tau: 0.005
init_log_alpha: 1.0
policy_delay: 2
td_bound: 1.0
loss_stabiliser: 0.1
target_noise_clip: 3.0
eval_every: 500000
eval_episodes: 10
checkpoint_every: 2000000
log_every: 409600
