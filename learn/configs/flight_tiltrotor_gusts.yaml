# flight_tiltrotor.yaml with a push per episode (FlightConditions.gust_force_g): a level force of
# up to 0.6 m g for 0.5 s from a random step of the episode's first half, what `bench flights
# --gusts on` gives a mission (`sitl --gust 6,0.5,8,0,0`: 8 N on 1.5 kg). Trained without it, the
# shipped tilt-rotor hands a gust through a 30 ms link to the PID. Seed 0 of this recipe flies every
# case of the flight grid on the policy, and 8 of its 10 seeds every gust flight; every seed reaches
# 198-200 hover starts (results/flight_task.md, stop 42). A candidate, not yet shipped.
base: flight_tiltrotor
flight:
  gust_force_g: 0.6
