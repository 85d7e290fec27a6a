# Table 2 of the paper, exactly: lr 5e-5 (linear schedule), Adam (0.9, 0.999), gamma 0.95,
# GAE lambda 0.95, clip 0.2, 10 epochs, minibatch 32, value coefficient 0.5, constant
# sigma^2 = 1, 2e6 iterations. The paper does not give the rollout length or the number
# of environments; one environment and 2048 steps per rollout are the PPO defaults of the
# implementation it cites (pytorch-a2c-ppo-acktr).
total_steps: 2000000
num_envs: 1
num_steps: 2048
learning_rate: 0.00005
anneal_lr: true
adam_betas: [0.9, 0.999]
gamma: 0.95
gae_lambda: 0.95
update_epochs: 10
minibatch_size: 32
clip_coef: 0.2
vf_coef: 0.5
ent_coef: 0.0
max_grad_norm: 0.5
sigma: constant
final_sigma: 1.0
init_sigma: 1.0
reward_scale: 1.0
control_substeps: 1
so3_episodes: 500
hidden: 64
checkpoint_every: 50
