# A quick campaign, a subset of the bundled one: the two short missions on both vehicles, calm,
# with the paper's tilt servo fault and with a weak motor (12 flights, about a minute and a half on
# 2 cores).
missions: [hover, square]
vehicles: [quadcopter, tiltrotor]
faults: [none, stuck_tilt_servo, weak_motor]
seeds: [0]
timeout_s: 60
