# flight_tiltrotor.yaml with a push per episode (FlightConditions.gust_force_g): a level force of
# up to 0.6 m g for 0.5 s from a random step of the episode's first half, what `bench flights
# --gusts on` gives a mission (`sitl --gust 6,0.5,8,0,0`: 8 N on 1.5 kg). Trained without it, the
# shipped tilt-rotor hands a gust through a 30 ms link to the PID; seed 0 of this recipe flies every
# gust case on the policy (results/flight_task.md, stop 42). A candidate, not yet shipped.
base: flight_tiltrotor
flight:
  gust_force_g: 0.6
