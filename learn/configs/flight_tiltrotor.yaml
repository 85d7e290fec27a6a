# The flight task for the tilt-rotor, trained from scratch (Conventional-NN): flight.yaml
# (`base: flight`, every key but the three below), with the std decaying to 0.1 over 6M steps
# (flight.yaml: to 0.03 over 3M). A faster decay ends the tilt-rotor's exploration before it
# has learned to fly: every such run stalled at a mean episode of about 1 s, whatever else was
# on or off (results/flight_task.md, the table of runs). The flight section was found here and is now flight.yaml's too:
# - a control delay of 0-4 periods (flight.yaml's; at 0-8 the tilt-rotor stalls with only the
#   ground episodes besides), which this file cuts to 0-3, what a 30 ms sim link gives
#   (vectorpilot.simlink.control_delay_periods): trained for a delay it never meets, the
#   tilt-rotor is too gentle for a thrown start. Seeds 0 / 1 / 2 / 8 reached 190 / 189 / 193 / 195
#   of the 200 hover starts on 0-4 and 198 / 196 / 195 / 197 on 0-3 (results/flight_task.md,
#   2026-12-20);
# - only the previous action in the observation (RAPTOR's): the last 8 stall the tilt-rotor
#   with nothing else on;
# - moving goals in the takeoff and landing episodes (goal_speed_mps): the goal starts at the
#   vehicle and moves as the navigator's carrot does. With the goal standing 0.3-1.5 m above,
#   drifting aside while climbing cost almost nothing (a second-order term of the distance),
#   and the policy drifted 0.3-0.5 m aside on every lift-off (cross-track p95 0.46-0.52 m in
#   the square); with the moving goal, 0.21-0.28 m. Adding airborne legs with moving goals as
#   well (20% of episodes) loosened the heading to 7-14 deg p95 at the holds, and was left out
#   (`leg_fraction`, 2026-12-21: at 10% of the airborne episodes, with the delay input and
#   alpha_p_axes, 4 of 6 seeds keep the path within 0.3 m, a heading weight of 1.0 keeps the
#   heading; not yet on every seed: results/flight_task.md, "Mission legs in training").
# `vectorpilot train --vehicle tiltrotor --config flight_tiltrotor`. With the layouts now the
# same, `--from-quadcopter` trains a developmental one from flight.yaml's quadcopter; on one
# seed it was no better (results/flight_task.md, 2026-12-19).
base: flight
total_steps: 6000000
final_sigma: 0.1
flight:
  delay_steps_max: 3
