# The flight task for the tilt-rotor, trained from scratch (Conventional-NN): flight.yaml
# (`base: flight`, every key but the seven below), with the std decaying to 0.1 over 5M steps
# (flight.yaml: to 0.03 over 3M). A faster decay ends the tilt-rotor's exploration before it
# has learned to fly: every such run stalled at a mean episode of about 1 s, whatever else was
# on or off (results/flight_task.md, the table of runs). The flight section was found here and is now flight.yaml's too:
# - a control delay of 0-4 periods (flight.yaml's; at 0-8 the tilt-rotor stalls with only the
#   ground episodes besides), which this file cuts to 0-3, what a 30 ms sim link gives
#   (vectorpilot.simlink.control_delay_periods): trained for a delay it never meets, the
#   tilt-rotor is too gentle for a thrown start;
# - only the previous action in the observation (RAPTOR's): the last 8 stall the tilt-rotor
#   with nothing else on;
# - moving goals in the takeoff and landing episodes (goal_speed_mps): the goal starts at the
#   vehicle and moves as the navigator's carrot does (cross-track p95 in the square 0.21-0.28 m
#   against 0.46-0.52 m with standing goals).
# What this file adds to flight.yaml besides (results/flight_task.md, 2026-12-20 to 12-21):
# - the delay input (delay_input): the policy is told the delay it flies through, which the
#   autopilot measures on the sim link;
# - a cost of the position error per axis (alpha_p_axes): the Euclidean |e_p| charges a
#   vehicle 0.3 m high while trailing its carrot 0.6 m only 0.07 m, and the policies cruised
#   0.25-0.3 m above the mission;
# - five update epochs of minibatches of 2,048 (flight.yaml: ten of 4,096), the same number of
#   gradient steps on half the samples each, over 5M steps: a run in about 300 s on stop 37's
#   2-core machine, where a seed's two flight pilots trained in a median of 331 s (414 s on
#   stop 38's slower one, results/flight_task.md).
# Flown as the autopilot flies them, the heading shown waiting for the body to come level
# (autopilot/control/trim.py, POL_YAW_LEVEL), seeds 0-9 reach 198-200 of the 200 hover starts
# (every seed at the target), and every lockstep mission completes on 100% policy
# (results/flight_task.md, 2026-12-21, stop 37). The shipped tilt-rotor is seed 3 of
# flight_tiltrotor_gusts.yaml (this with a push per episode; since stop 45, seed 0 from stop 43); before, seed 0 of
# flight_tiltrotor_long.yaml (ten epochs of 4,096 over 9M steps, 757 s: 199-200 on every seed,
# and its missions keep closest to the path); 10 epochs of 4,096 over 6M gave 198-200.
# `vectorpilot train --vehicle tiltrotor --config flight_tiltrotor`. With the layouts now the
# same, `--from-quadcopter` trains a developmental one from flight.yaml's quadcopter; on one
# seed it was no better (results/flight_task.md, 2026-12-19).
base: flight
total_steps: 5000000
update_epochs: 5
minibatch_size: 2048
final_sigma: 0.1
alpha_p_axes: 0.5
flight:
  delay_steps_max: 3
  delay_input: true
