# What trains best per wall-clock second on 2 CPU cores (calibrated on this machine):
# 100 Hz control, a 1 s horizon (gamma 0.99), big minibatches, and a standard deviation
# decayed from 0.4 to 0.1 over the run: with a learned log-std the policy stays noisy
# and settles 0.15-0.8 m off the goal.
total_steps: 3000000
num_envs: 64
num_steps: 128
learning_rate: 0.0003
anneal_lr: true
adam_betas: [0.9, 0.999]
gamma: 0.99
gae_lambda: 0.95
update_epochs: 10
minibatch_size: 4096
clip_coef: 0.2
vf_coef: 0.5
ent_coef: 0.0
max_grad_norm: 0.5
sigma: scheduled
init_sigma: 0.4
final_sigma: 0.1
reward_scale: 0.1
control_substeps: 1
so3_episodes: 500
hidden: 64
checkpoint_every: 50
