# The recipe of the flight-task tilt-rotor shipped from stop 36 to stop 43 (seed 0, sha256
# e2729519...; since then flight_tiltrotor_gusts.yaml's): flight_tiltrotor.yaml as it was at stop 36, ten update epochs of minibatches of
# 4,096 over 9M steps (the std and the learning rate decaying over the 9M). Over seeds 0-9 it
# reaches 199-200 of the 200 hover starts with the autopilot's heading wait, and its seed 0
# flies every mission target in every case of the flight benchmark; a run takes about 757 s
# alone on the 2-core machine (flight_tiltrotor.yaml trains in well under half that;
# results/flight_task.md, 2026-12-21).
# `vectorpilot train --vehicle tiltrotor --config flight_tiltrotor_long --seed 0`
base: flight_tiltrotor
total_steps: 9000000
update_epochs: 10
minibatch_size: 4096
