# The recipe of the shipped flight-task quadcopter (autopilot/policies/flight/quadcopter.npz,
# seed 7, since stop 44): flight.yaml with a push per episode (FlightConditions.gust_force_g: a
# level force of up to 0.6 m g for 0.5 s, as flight_tiltrotor_gusts gives the tilt-rotor), the
# std decaying to 0.1 instead of 0.03, twice the heading weight and the cost of the position
# error per axis (alpha_p_axes, as the tilt-rotor's recipe). Trained on the push alone (0.3-0.6 g),
# the quadcopter still handed the flight grid's gust (`bench flights --gusts on`: 8 N on 1.5 kg)
# to the PID on the speed envelope, or lost its path in calm air (0.35-0.41 m): the slower decay
# keeps it on the policy, the heading weight takes back the headings the decay loosens, the
# per-axis cost keeps the path. Every seed 0-9 reaches 199-200 hover starts and flies the lockstep
# half of the flight grid on 100% policy; seed 7 flies every case of the whole grid on the policy
# at every mission target (results/flight_task.md, stop 44). About 4 minutes a run here.
# `vectorpilot train --vehicle quadcopter --config flight_gusts --seed 7`
base: flight
final_sigma: 0.1
alpha_yaw: 1.0
alpha_p_axes: 0.5
flight:
  gust_force_g: 0.6
