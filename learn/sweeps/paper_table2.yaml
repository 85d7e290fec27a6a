# Do the paper's own Table 2 settings (gamma 0.95, constant sigma^2 = 1) learn at all?
# `--config paper` at 100 Hz stayed flat for 2M steps (results/README.md, "The `paper`
# configuration, as measured"). The authors' released code stepped at 20 Hz (5 physics steps
# per action, where gamma 0.95 spans 1 s, not 0.2 s) and learned its standard deviation:
# both, each against the paper's, over three seeds, for the paper's 2M steps.
base: paper
vehicle: quadcopter
search: grid
space:
  control_substeps: [1, 5]
  sigma: [constant, learned]
seeds: [0, 1, 2]
steps: 2000000
selection_trials: 200
