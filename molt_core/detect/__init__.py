"""Ball detection and colour identification (the paper's Procedure 2).

- ``balls``: ``detect_balls`` (circles on the baize from edges, the lit caps and colour) and
  ``identify_balls`` (each detection named after the game's balls);
- ``cap``: the lamp highlight on a ball's top, which finds a ball whatever the cloth's colour;
- ``colour``: colour votes against the game's HSV ranges; ``rack``: touching balls of a rack;
- ``refine``: sub-pixel centres; ``kernels``: the Hough and gradient kernels.

The package's face is ``detect_balls``, ``identify_balls``, ``Detection``, ``DetectionParams`` and
``TooFewBalls``.
"""
from molt_core.detect.balls import Detection, DetectionParams, TooFewBalls, detect_balls, identify_balls

__all__ = ["Detection", "DetectionParams", "TooFewBalls", "detect_balls", "identify_balls"]
