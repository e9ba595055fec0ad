"""Baize segmentation (the paper's Procedure 1): where the playing cloth is in a frame.

- ``segment``: ``find_baize`` (the baize's quadrilateral, to the cushion noses) and
  ``find_baize_candidates``, over ``lines`` (edge map, Hough lines, families of sides),
  ``refine`` (sub-pixel side fits on colour gradients) and ``bed`` (the bed plane under the
  cushions' shadow band).

The package's face is ``find_baize``, ``find_baize_candidates``, ``BaizeNotFound`` and ``BaizeParams``.
"""
from molt_core.baize.segment import BaizeNotFound, BaizeParams, find_baize, find_baize_candidates

__all__ = ["BaizeNotFound", "BaizeParams", "find_baize", "find_baize_candidates"]
