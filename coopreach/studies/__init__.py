"""The report's studies: each computes, plots and writes up one result of the decks.

Modules: :mod:`~.report` (``coopreach reproduce``: every experiment and the Markdown report),
:mod:`~.delay` (seed 000's delayed spring: simulated stability map against the exact
boundary), :mod:`~.camera` (a miscalibrated camera's reaching law), :mod:`~.robots` (each robot
scenario as the robot would see it), :mod:`~.natural_motion` (SPEC §6.5's measures across
couplings). Importing this package imports none of them (they pull in scipy and the sweeps).
"""
