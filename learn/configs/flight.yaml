# The flight task: fast.yaml's recipe on the paper's hover, flown in the conditions the
# autopilot really meets (learn.task.FlightConditions), with the flight observation layout
# (errors in the setpoint's heading frame, the previous action) and a heading reward.
# The noise is that of the sensor estimator under `--sensor-noise typical` (measured:
# position error std 7-8 cm horizontal and 2.5 cm vertical, drifting with the GPS; velocity
# 8 mm/s; attitude 4 mrad mean; rates 5 mrad/s). The std decays to 0.03 (fast: 0.1): the
# heading then held within 3 deg instead of 9. Starting headings stay the paper's
# (+-75 deg of error): from further round the quadcopter's weak yaw authority lost a third
# of the starts (the supervisor's heading envelope, 90 deg, hands those to the PID). The
# goal bonus is smaller and a smooth precision bonus added: with the bonus ball alone the
# policy settled at its rim, 19 cm above the goal.
# The flight section is the tilt-rotor's (flight_tiltrotor.yaml, which has since cut the delay
# to 0-3; on 0-3 this quadcopter's seeds 0 and 5 reached 199 of 200, as on 0-4): a delay of 0-4
# periods (a 30 ms sim link gives 3), only the previous action in the observation, and moving
# goals on takeoff and landing. With 0-8 periods and the last 8 actions, 3 of 10 seeds met
# the hover target and 3 settled 0.35-1.1 m off the goal; with this section, 10 of 10 meet
# it (198-199 of 200, median and p95 at most 0.2 cm), and seed 5, shipped until stop 44, meets every
# mission target on sensor-noise seeds 0-3 (results/flight_task.md, 2026-12-19). The
# previous action alone with 0-8 periods still left seed 1 37 cm off. Its tilt-rotor stage
# does not learn (the std decays too fast for it): flight_tiltrotor.yaml trains the tilt-rotor.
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
  action_history: 1
  delay_steps_max: 4
  position_noise_m: 0.06
  velocity_noise_mps: 0.02
  attitude_noise_rad: 0.01
  rate_noise_rads: 0.01
  tilt_noise_rad: 0.005
  disturbance_force_g: 0.05
  dynamics_spread: 0.1
  takeoff_fraction: 0.1
  landing_fraction: 0.1
  goal_speed_mps: 1.5
