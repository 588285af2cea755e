# barswarm aggregation at the size of the paper's robot experiment (3 bars).
# Every key but neighbor_sets is a BarSwarmConfig field; null keeps the scenario's value.
# Override from the command line, e.g. task.max_cycles=200 task.embodiment=unicycle;
# any other field with +task.FIELD=VALUE.
scenario: paper_experiment
embodiment: null
topology: null
max_cycles: null
# not an env field: true gives the models ("bar", "own") and ("bar", "neighbors") (n_slots x 7),
# the set input of BenchMARL's DeepSets, instead of the flat ("bar", "observation")
neighbor_sets: false
