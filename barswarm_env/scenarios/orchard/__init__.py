"""The orchard scenarios (``orchard``, ``orchard_aggregate``, ``orchard_transit``): bars among rows of tree trunks.

Everything the orchard needs lives in this folder: ``scenario`` (the scenario classes, the
trunk slot's fields ``TRUNK``), ``layout`` (planting the rows), ``potential`` (the trunk barrier
and goal attraction of the reward), ``trunk_sensing`` (the grid index and the nearest trunks),
``trunk_kernel`` (its compiled form) and ``disc_distance`` (the exact segment-to-disc distance).
The registry (``scenarios.registry``) names ``scenario``'s classes; docs/orchard.md is the reference.
"""
