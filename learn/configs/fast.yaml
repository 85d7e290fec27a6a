# What trains best per wall-clock second on 2 CPU cores (calibrated on this machine):
# 100 Hz control, a 1 s horizon (gamma 0.99), big minibatches, and a standard deviation
# decayed from 0.4 to 0.1 over the run: with a learned log-std the policy stays noisy
# and settles 0.15-0.8 m off the goal.
# Three departures from the paper's task, all only in training (evaluation keeps the paper's
# starts and reward): a goal bonus of 5 per step within 0.2 m (the released code gave 15
# within 0.087 m), because without it the policy often settled 0.2-0.7 m above the goal,
# where exploration noise was least likely to drop it out of the cube (quadcopter seed 3:
# 8 of 200 starts reached; with the bonus 198); starting attitudes within +-75 deg
# instead of +-60 deg, so that the paper's hardest starts lie inside the training set
# (they were most of the remaining failures); and training episodes of 3 s (300 steps, the
# truncation bootstrapped from the critic) rather than 15 s, five times as many starts, so
# more of the data is recovery rather than hovering (tilt-rotor seeds 0 and 1: 192 and 188
# of 200 starts reached with 15 s episodes, 196 and 198 with 3 s; 1.5 s episodes broke
# the precision: 28-30).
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
train_attitude_max_rad: 1.309
hidden: 64
checkpoint_every: 50
goal_bonus: 5.0
goal_bonus_radius_m: 0.2
train_max_steps: 300
