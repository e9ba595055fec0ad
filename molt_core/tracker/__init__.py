"""MOLT, the multi-object local trackers algorithm (paper Section 3.2), paper-faithful and shipped.

- ``tracker``: ``MoltTracker``, the object driven once per frame; ``params``: ``MoltParams``,
  ``TrackArrays`` and ``BallInit``; ``cores``: the two cores behind it (array set-up, the per-frame
  calls, the tracks assembled); ``layout``: the kernels' array columns and flags;
  ``kernels``: histograms, bins and random numbers shared by both modes;
- the paper as written: ``paper``;
- the shipped frame by stage: ``shipped`` (the frame kernel), ``search`` (the populations, the
  window scores, the table scan), ``priors`` (the search set-up: motion, contacts, wide searches),
  ``refine`` (sub-pixel centres), ``update`` (locks, velocities, pots, the reported row);
- the reported centres: ``fit`` (the silhouette circle fit), ``silhouette`` (its kernels),
  ``streak`` (a streaked mover's middle), ``exposure`` (the shutter measured from the streaks);
- the rest: ``held`` (the empty table under a held ball, the bare-cloth test), ``net`` (the safety
  net: lost balls put back on global detections), ``bench`` (the drawn disc clips and the core
  benchmark, for the bench, the warm-up and the tests).

The package's face is ``MoltTracker``, ``MoltParams``, ``TrackArrays``, ``BallInit`` and
``PAPER_PX_PER_MM``.
"""
from molt_core.tracker.params import PAPER_PX_PER_MM, BallInit, MoltParams, TrackArrays
from molt_core.tracker.tracker import MoltTracker

__all__ = ["PAPER_PX_PER_MM", "BallInit", "MoltParams", "MoltTracker", "TrackArrays"]
