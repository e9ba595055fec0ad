"""Shot insights: from a tracked shot to what a player understands.

- ``shot``: ``analyse_shot`` (the smoothed track, the events, the per-ball and per-shot figures),
  ``events_so_far`` (what a budget-cut analysis has found), ``mark_pots``;
- ``ball_motion``: each ball's track as constant-acceleration pieces between contacts
  (``analyse_motion``), over ``smooth`` (the piecewise fit, its kernels, memo and NumPy
  reference) and ``partition_kernels``;
- ``events``: strike, collision, cushion, pot and rest events, with ``bounces`` (what a velocity
  jump bounced off), ``cushions`` (slow, pushed and blurred contacts), ``pockets`` (pocket
  mouths) and ``unexplained`` (tracks no ball explains).

The package's face is ``analyse_shot``, ``events_so_far``, ``mark_pots`` and ``SUMMARY_SCHEMA``.
"""
from molt_core.insights.shot import SUMMARY_SCHEMA, analyse_shot, events_so_far, mark_pots

__all__ = ["SUMMARY_SCHEMA", "analyse_shot", "events_so_far", "mark_pots"]
