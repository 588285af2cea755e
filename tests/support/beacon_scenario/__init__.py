"""A test-only scenario with its own parameters and its own expert: one folder plus a registry line each.

``scenario`` (the ``Beacon`` scenario: the plain aggregation task plus a beacon whose distance to
the swarm's centroid is a metric), ``params`` (``BeaconParams``, the scenario's own parameters) and
``expert`` (``BeaconExpert``, its expert policy). ``tests/barswarm_env/test_scenario_params.py`` registers the
scenario (``barswarm_env.scenarios.register``) and its expert (``baselines.experts.register_expert``).
"""
