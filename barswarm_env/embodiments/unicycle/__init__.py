"""The ``unicycle`` embodiment (paper section V-A): each bar carried by two differential-drive robots.

Everything the unicycle needs lives in this folder: ``embodiment`` (the plug-in ``EMBODIMENT``:
actions, observation block, metrics, render extras), ``world`` (the pymunk world of bars and
robots, the robots' collision category) and ``robots`` (the robots' control points, observation
and spacing error). The embodiment registry (``barswarm_env.embodiments``) names ``embodiment``.
"""
