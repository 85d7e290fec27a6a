# The flight task: fast.yaml's recipe on the paper's hover, flown in the conditions the
# autopilot really meets (learn.task.FlightConditions), with the flight observation layout
# (errors in the setpoint's heading frame, the last actions) and a heading reward.
# The noise is that of the sensor estimator under `--sensor-noise typical` (measured:
# position error std 7-8 cm horizontal and 2.5 cm vertical, drifting with the GPS; velocity
# 8 mm/s; attitude 4 mrad mean; rates 5 mrad/s). The delay, 0-8 periods, covers a 30 ms sim
# link (the simulator delays its frames: 4 periods from state to rotors) with margin; 0-5
# trained a quadcopter that settled 30 cm off. The std decays to 0.03 (fast: 0.1): the
# heading then held within 3 deg instead of 9. Starting headings stay the paper's
# (+-75 deg of error): from further round the quadcopter's weak yaw authority lost a third
# of the starts (the supervisor's heading envelope, 90 deg, hands those to the PID). The
# goal bonus is smaller and a smooth precision bonus added: with the bonus ball alone the
# policy settled at its rim, 19 cm above the goal. Trains quadcopters that meet the hover
# target on seeds 0, 2 and 3 of 0-9; 1, 4 and 7 settle 0.35-1.1 m above the goal (results/flight_task.md). Its tilt-rotor stage does not learn (the std decays too fast for it,
# and the 8-action history and 0-8 periods of delay each stall it): flight_tiltrotor.yaml
# trains the tilt-rotor.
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
final_sigma: 0.03
reward_scale: 0.1
control_substeps: 1
so3_episodes: 500
train_attitude_max_rad: 1.309
hidden: 64
checkpoint_every: 50
goal_bonus: 2.0
goal_bonus_radius_m: 0.2
train_max_steps: 300
alpha_yaw: 0.5
precision_bonus: 4.0
precision_scale_m: 0.08
flight:
  action_history: 8
  delay_steps_max: 8
  position_noise_m: 0.06
  velocity_noise_mps: 0.02
  attitude_noise_rad: 0.01
  rate_noise_rads: 0.01
  tilt_noise_rad: 0.005
  disturbance_force_g: 0.05
  dynamics_spread: 0.1
  takeoff_fraction: 0.1
  landing_fraction: 0.1
