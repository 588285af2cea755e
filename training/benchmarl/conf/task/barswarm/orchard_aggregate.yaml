# barswarm among tree rows (docs/orchard.md): spawn in the corridors, aggregate without touching a trunk.
# Every key but neighbor_sets is a BarSwarmConfig field; null keeps the scenario's value.
# Override from the command line, e.g. task.max_cycles=200 task.embodiment=unicycle;
# any other field with +task.FIELD=VALUE.
scenario: orchard_aggregate
embodiment: null
topology: null
max_cycles: null
# not an env field; the orchard's trunk block follows the neighbour slots, so keep the flat observation
neighbor_sets: false
