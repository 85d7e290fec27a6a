# The bundled missions against the bundled fault files (and none), on both vehicles, one seed:
# 4 missions x 2 vehicles x 5 fault settings = 40 flights, about 10 minutes on 2 cores. The
# survey mission (13 items, over a minute of flight each) is left out to keep it so; add it
# to `missions` for the whole set.
missions: [hover, square, headings, paper_tour]
vehicles: [quadcopter, tiltrotor]
faults: [none, stuck_tilt_servo, weak_motor, lossy_link, gusts]
seeds: [0]
controller: policy
estimator: sensors
timeout_s: 90
