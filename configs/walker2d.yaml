# walker2d: the official D2AC hyperparameters (shared/paper/official-implementation.md).
# 1e6 updates at about 20 env steps per update (2e7 env steps), as the official 1e6
# iterations x sample_batch_size 20: 256 parallel envs x 13 updates per vector step
# (19.7 env steps per update). A wider layout steps faster but can learn less per update: at
# about 2e5 updates 4096 x 204 trailed 256 x 13 on hopper with the in-flight input (constant 5
# 1876 against 2984, uniform 2391 against 2858) and on walker2d with the paper's target in all
# four delays (constant 5 1312 against 2646); docs/SDR_LAW.md, "The default". On a CPU,
# lower num_envs/updates_per_step together (e.g. --num-envs 20 --set updates_per_step=1),
# and log_every with them (e.g. --set log_every=4000): it is the chunk the total rounds up to.
env: walker2d
algo: d2ac
obs_delay: none
action_delay: none
episode_length: 1000
backend: mjx
num_envs: 256
updates_per_step: 13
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
log_every: 256000
