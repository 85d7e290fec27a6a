# The recipe of the shipped flight-task tilt-rotor (autopilot/policies/flight/tiltrotor.npz,
# seed 3 since stop 45; seed 0 at stop 43): flight_tiltrotor.yaml with a push per episode
# (FlightConditions.gust_force_g), a level force of up to 0.6 m g for 0.5 s from a random step of
# the episode's first half, what `bench flights --gusts on` gives a mission (`sitl --gust
# 6,0.5,8,0,0`: 8 N on 1.5 kg). Trained without it, the tilt-rotor shipped before hands that gust
# through a 30 ms link to the PID. Every seed 0-9 reaches 198-200 hover starts. Seed 3 flies all
# 40 policy cases of the flight grid on the policy, 39 at every mission target (through 30 ms on
# the sensor estimator in the gust the headings mission touches down at 0.51 m/s); seed 0, 35 (a
# push across the path on the true state takes it 0.36-0.38 m off). Seeds 3, 4, 6 and 12 of 0-17
# meet every target on the grid's lockstep half (results/flight_task.md, stops 42, 43 and 45). A
# run takes 150-320 s on the AVX-512 2-core machines, by hour and machine.
# `vectorpilot train --vehicle tiltrotor --config flight_tiltrotor_gusts --seed 3`
base: flight_tiltrotor
flight:
  gust_force_g: 0.6
