"""A memo of one ball's boundary placements and boundary time searches (``molt_core.insights.ball_motion``).

The candidate chains of ``_drop_short`` and the refits after a merge or a split repeat most
placements and searches unchanged; the memo answers those from the first computation. Every
entry is keyed by all the inputs the computation reads (sample range, the weights there, kinds,
constraints, the other boundary times, the search range, sigma and the ridge), so the memo
changes no result. t and y are fixed for one memo (one ball's analysis).
"""
import numpy as np

from molt_core.insights.smooth import BoundaryFit, SmoothParams, profile_boundary, search_boundary_tau


class FitMemo:
    """Boundary placements (``boundary``) and boundary time searches (``search``) of one ball."""

    def __init__(self) -> None:
        self.bounds: dict = {}
        self.searches: dict = {}

    def boundary(self, t, y, w, la: int, ra: int, lm: bool, rm: bool, lo: float, hi: float, sigma: float,
                 params: SmoothParams, ridge: float) -> BoundaryFit:
        key = (la, ra, lm, rm, lo, hi, sigma, ridge, w[la:ra].tobytes())
        fit = self.bounds.get(key)
        if fit is None:
            fit = profile_boundary(t[la:ra], y[la:ra], w[la:ra], lm, rm, lo, hi, sigma, params.stop_c1_chi2,
                                   accel_ridge=ridge)
            self.bounds[key] = fit
        return fit

    def search(self, t, y, w, kinds: np.ndarray, taus: np.ndarray, conts: np.ndarray, b: int, lo: float, hi: float,
               coarse: float, ridge: float, reach: int) -> float:
        p0, p1 = max(0, b - reach + 1), min(len(kinds) - 1, b + reach)
        i0 = 0 if p0 == 0 else int(np.searchsorted(t, taus[p0 - 1], side="left"))
        i1 = len(t) if p1 >= len(taus) else int(np.searchsorted(t, taus[p1], side="left"))
        others = np.array(taus[p0:p1], dtype=np.float64)
        others[b - p0] = np.nan          # the searched time is no input
        key = (i0, i1, b - p0, np.asarray(kinds[p0:p1 + 1], dtype=np.int64).tobytes(),
               np.asarray(conts[p0:p1], dtype=np.int64).tobytes(), others.tobytes(), lo, hi, coarse, ridge, reach,
               w[i0:i1].tobytes())
        tau = self.searches.get(key)
        if tau is None:
            tau = search_boundary_tau(t, y, w, kinds, taus, conts, b, lo, hi, coarse, ridge, reach)
            self.searches[key] = tau
        return tau
