# The recipe of the shipped flight-task tilt-rotor (autopilot/policies/flight/tiltrotor.npz,
# seed 0, since stop 43): flight_tiltrotor.yaml with a push per episode
# (FlightConditions.gust_force_g), a level force of up to 0.6 m g for 0.5 s from a random step of
# the episode's first half, what `bench flights --gusts on` gives a mission (`sitl --gust
# 6,0.5,8,0,0`: 8 N on 1.5 kg). Trained without it, the tilt-rotor shipped before hands that gust
# through a 30 ms link to the PID. Seed 0 of this recipe flies all 40 policy cases of the flight
# grid on the policy, 35 at every mission target (a push across the path on the true state takes
# it 0.36-0.38 m off), and 8 of its 10 seeds every gust flight; every seed reaches 198-200 hover
# starts (results/flight_task.md, stops 42 and 43). A run takes about 150 s
# on the AVX-512 2-core machine.
# `vectorpilot train --vehicle tiltrotor --config flight_tiltrotor_gusts --seed 0`
base: flight_tiltrotor
flight:
  gust_force_g: 0.6
