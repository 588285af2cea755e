# barswarm among tree rows (docs/orchard.md): from the west headland to the goal disc, aggregated.
# Every key but neighbor_sets is a BarSwarmConfig field; null keeps the scenario's value.
# Override from the command line, e.g. task.max_cycles=200 task.embodiment=unicycle;
# any other field with +task.FIELD=VALUE.
scenario: orchard_transit
embodiment: null
topology: null
max_cycles: null
# not an env field; the orchard's trunk block follows the neighbour slots, so keep the flat observation
neighbor_sets: false
