"""Baize segmentation (paper Procedure 1): find the playing area's four corners in a frame.

Colour-invariant by construction: it looks only at edges (Canny on every colour channel,
dilated), straight lines through them (Hough), the intersections of those lines inside the
image, and quadrilaterals of them whose shape matches the known baize size. Baize colour,
diamonds, pockets and markers are never used.

The playing area is the rectangle of the cushion noses. Around it an overhead view shows a
family of nested, nearly parallel rectangles (the shadow line just inside the noses, the
cushion backs, the rail edges). The rail and cushion-back rectangles are rejected by their
aspect ratio; among the nested candidates that fit the aspect the outermost one whose sides
are well supported by edges is the nose (the shadow line lies inside it, the cushion backs
outside, and the cushion between them is featureless).

Pixel coordinates follow ``molt_core.geometry``: (0, 0) is the centre of the top-left pixel.
Frames are expected undistorted (see ``molt_core.lens``); with mild barrel distortion the
corners still come out right because each side is fitted as the best straight line.
"""
from dataclasses import dataclass, replace
from typing import List, Optional, Tuple

import cv2
import numpy as np

from molt_core.baize import lines as baize_lines
from molt_core.baize.bed import snap_to_falling_edges, to_bed_plane
from molt_core.baize.lines import edge_map, side_support
from molt_core.baize.refine import colour_gradients, expand_over_shadow, refine_corners
from molt_core.geometry import BaizeGeometry, order_corners

__all__ = ["BaizeNotFound", "BaizeParams", "find_baize", "find_baize_candidates", "side_support"]


class BaizeNotFound(ValueError):
    """No quadrilateral in the frame fits the baize size; the message says what was seen."""


@dataclass(frozen=True)
class BaizeParams:
    """Tuning of the segmentation. Defaults work from 640x480 to 1920x1080.

    work_width_px: lines are searched on a copy scaled to this width (corners are refined
    at full resolution). canny_low/high: Canny thresholds on each blurred colour channel.
    aspect_tolerance: allowed relative error of the long/short side ratio.
    scale_tolerance: allowed relative error of px/mm when ``expected_px_per_mm`` is given.
    min_support: least mean fraction of the sides covered by edges; min_side_support: the
    least for any one side.
    scale_sigma: how fast the score falls with the relative scale error (expected scale given).
    shadow_band_frac: widest shadow band (fraction of the short side) that a side is moved
    across, outwards, to reach the cushion nose (0 disables it).
    max_mismatch: largest chromaticity difference across opposite sides (see
    ``_opposite_sides_mismatch``) of a quadrilateral that may be the baize; above it a side
    is not what its opposite side is (an arm over a cushion, a rail edge paired with a nose)
    and no baize is better than that one (callers look at other frames).
    weak_edge_factor: the Canny thresholds are multiplied by it for a second search when the
    first finds nothing or is less confident than retry_below_confidence (1 disables it); its
    answer is taken when at least retry_min_confidence and, if the first found one, more
    confident by ``RETRY_MARGIN`` (the weaker edges find more, wrong rectangles among them).
    """

    work_width_px: int = 640
    canny_low: float = 20.0
    canny_high: float = 50.0
    max_lines: int = 48
    family_tolerance_deg: float = 12.0
    aspect_tolerance: float = 0.035
    scale_tolerance: float = 0.25
    min_short_side_frac: float = 0.2
    min_support: float = 0.5
    nest_support_ratio: float = 0.8
    line_support_ratio: float = 0.5
    scale_sigma: float = 0.1
    mismatch_sigma: float = 0.08
    min_side_support: float = 0.35
    max_side_angle_deg: float = 3.5
    max_corner_deviation_deg: float = 1.5
    shadow_band_frac: float = 0.03
    max_mismatch: float = 0.5
    weak_edge_factor: float = 0.5
    retry_below_confidence: float = 0.7
    retry_min_confidence: float = 0.5

    def __post_init__(self) -> None:
        checks = (("work_width_px", self.work_width_px, 160, 4096), ("canny_low", self.canny_low, 1.0, 500.0),
                  ("canny_high", self.canny_high, 1.0, 1000.0), ("max_lines", self.max_lines, 8, 200),
                  ("family_tolerance_deg", self.family_tolerance_deg, 1.0, 30.0),
                  ("aspect_tolerance", self.aspect_tolerance, 0.005, 0.3), ("scale_tolerance", self.scale_tolerance, 0.01, 1.0),
                  ("min_short_side_frac", self.min_short_side_frac, 0.01, 1.0), ("min_support", self.min_support, 0.0, 1.0),
                  ("nest_support_ratio", self.nest_support_ratio, 0.0, 1.0),
                  ("line_support_ratio", self.line_support_ratio, 0.0, 1.0),
                  ("scale_sigma", self.scale_sigma, 0.01, 1.0), ("mismatch_sigma", self.mismatch_sigma, 0.001, 10.0), ("min_side_support", self.min_side_support, 0.0, 1.0), ("max_side_angle_deg", self.max_side_angle_deg, 0.1, 20.0),
                  ("max_corner_deviation_deg", self.max_corner_deviation_deg, 0.1, 20.0), ("shadow_band_frac", self.shadow_band_frac, 0.0, 0.1),
                  ("max_mismatch", self.max_mismatch, 0.01, 10.0), ("weak_edge_factor", self.weak_edge_factor, 0.1, 1.0),
                  ("retry_below_confidence", self.retry_below_confidence, 0.0, 1.0),
                  ("retry_min_confidence", self.retry_min_confidence, 0.0, 1.0))
        for name, value, lo, hi in checks:
            if not (lo <= value <= hi):
                raise ValueError(f"BaizeParams.{name}={value} must be in [{lo}, {hi}]")
        if self.canny_low > self.canny_high:
            raise ValueError(f"BaizeParams.canny_low={self.canny_low} must not exceed canny_high={self.canny_high}")


@dataclass(frozen=True)
class _Candidate:
    corners: np.ndarray  # (4, 2) float64, work-image pixels, ordered clockwise from top-left
    aspect_error: float  # |log(aspect / expected)|
    support: float       # mean over the sides of the edge-covered fraction, in [0, 1]
    area: float
    scale_error: float = 0.0  # |log(px_per_mm / expected)|, 0 when no scale is expected
    symmetry: float = 0.0     # distance of the pairs' midpoints from the midlines, in tolerances
    mismatch: float = 0.0     # chromaticity difference across opposite sides (L1), arm-tolerant


def _check_frame(frame_bgr: np.ndarray) -> None:
    if not isinstance(frame_bgr, np.ndarray) or frame_bgr.ndim != 3 or frame_bgr.shape[2] != 3:
        shape = getattr(frame_bgr, "shape", None)
        raise ValueError(f"frame_bgr must be an (h, w, 3) uint8 BGR array, got shape {shape}")
    if frame_bgr.dtype != np.uint8:
        raise ValueError(f"frame_bgr must be uint8, got {frame_bgr.dtype}")
    h, w = frame_bgr.shape[:2]
    if h < 48 or w < 64:
        raise ValueError(f"frame_bgr is {w}x{h} px: too small to find a baize (need at least 64x48)")


def _check_size(size_mm: Tuple[float, float]) -> Tuple[float, float]:
    try:
        length, width = (float(v) for v in size_mm)
    except (TypeError, ValueError):
        raise ValueError(f"size_mm must be (length_mm, width_mm), got {size_mm!r}") from None
    if not (width > 0.0 and length >= width):
        raise ValueError(f"size_mm={size_mm!r}: need length_mm >= width_mm > 0")
    return length, width


def _quad_candidates(lines: np.ndarray, fam_a: np.ndarray, fam_b: np.ndarray, shape: Tuple[int, int],
                     expected_aspect: float, size_mm: Tuple[float, float], expected_px_per_mm: Optional[float],
                     params: BaizeParams) -> Tuple[np.ndarray, np.ndarray]:
    """All quadrilaterals from a symmetric pair of lines of each family that pass the shape tests.

    Returns corners (M, 4, 2) in the order P(a1,b1), P(a1,b2), P(a2,b2), P(a2,b1), the
    aspect errors (M,) and the symmetry deviations (M,) in units of the midline tolerance.
    """
    h, w = shape
    la, lb = lines[fam_a], lines[fam_b]
    centre = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    min_gap = params.min_short_side_frac * min(h, w)
    tol = max(0.75, 0.0012 * max(h, w))
    pa, dev_a = baize_lines.symmetric_pairs(la, centre, min_gap, tol)
    pb, dev_b = baize_lines.symmetric_pairs(lb, centre, min_gap, tol)
    if len(pa) == 0 or len(pb) == 0:
        return np.zeros((0, 4, 2)), np.zeros(0), np.zeros(0)
    pts = baize_lines.intersections(la, lb)
    ka, kb = np.meshgrid(np.arange(len(pa)), np.arange(len(pb)), indexing="ij")
    ka, kb = ka.ravel(), kb.ravel()
    A1, A2, B1, B2 = pa[ka, 0], pa[ka, 1], pb[kb, 0], pb[kb, 1]
    symmetry = np.sqrt(dev_a[ka] ** 2 + dev_b[kb] ** 2) / tol  # in units of the tolerance
    quads = np.stack([pts[A1, B1], pts[A1, B2], pts[A2, B2], pts[A2, B1]], axis=1)  # (M, 4, 2)
    margin = 2.0
    inside = np.all(np.isfinite(quads), axis=(1, 2))
    q = np.where(np.isfinite(quads), quads, -1e9)
    inside &= np.all((q[..., 0] >= -margin) & (q[..., 0] <= w - 1 + margin)
                     & (q[..., 1] >= -margin) & (q[..., 1] <= h - 1 + margin), axis=1)
    quads, symmetry = quads[inside], symmetry[inside]
    if len(quads) == 0:
        return np.zeros((0, 4, 2)), np.zeros(0), np.zeros(0)
    side = np.linalg.norm(quads - np.roll(quads, -1, axis=1), axis=2)  # (M, 4): a1, b2, a2, b1
    along_a = (side[:, 0] + side[:, 2]) / 2.0
    along_b = (side[:, 1] + side[:, 3]) / 2.0
    long_side = np.maximum(along_a, along_b)
    short_side = np.minimum(along_a, along_b)
    with np.errstate(divide="ignore", invalid="ignore"):
        aspect = long_side / short_side
        parallel_ok = (np.minimum(side[:, 0], side[:, 2]) / np.maximum(side[:, 0], side[:, 2]) > 0.85) & \
                      (np.minimum(side[:, 1], side[:, 3]) / np.maximum(side[:, 1], side[:, 3]) > 0.85)
        aspect_error = np.abs(np.log(aspect / expected_aspect))
    # Opposite sides of a rectangle under mild perspective are nearly parallel.
    def direction(k: int) -> np.ndarray:
        d = np.roll(quads, -1, axis=1)[:, k] - quads[:, k]
        return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)

    max_sin = np.sin(np.deg2rad(params.max_side_angle_deg))
    for k in (0, 1):
        d1, d2 = direction(k), direction(k + 2)
        parallel_ok &= np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) <= max_sin
    # ... and meet at nearly right angles (a pair of lines cutting across the rail edges at a
    # slant makes a parallelogram, not a rectangle).
    max_cos = np.sin(np.deg2rad(params.max_corner_deviation_deg))
    for k in range(4):
        d1, d2 = direction(k), direction((k + 1) % 4)
        parallel_ok &= np.abs(np.sum(d1 * d2, axis=1)) <= max_cos
    ok = parallel_ok & (aspect_error <= params.aspect_tolerance) & (short_side >= min_gap)
    if expected_px_per_mm is not None:
        scale = (long_side / size_mm[0] + short_side / size_mm[1]) / 2.0
        ok &= np.abs(np.log(scale / expected_px_per_mm)) <= params.scale_tolerance
    # Convexity: consecutive cross products share a sign.
    d = np.roll(quads, -1, axis=1) - quads
    cross = d[:, :, 0] * np.roll(d, -1, axis=1)[:, :, 1] - d[:, :, 1] * np.roll(d, -1, axis=1)[:, :, 0]
    ok &= np.all(cross > 0, axis=1) | np.all(cross < 0, axis=1)
    return quads[ok], aspect_error[ok], symmetry[ok]


def find_baize_candidates(frame_bgr: np.ndarray, size_mm: Tuple[float, float],
                          expected_px_per_mm: Optional[float] = None,
                          params: BaizeParams = BaizeParams()) -> Tuple[List[_Candidate], float, dict]:
    """Every quadrilateral that fits the baize, scored; the frame-to-work scale; diagnostics.

    Corners are in work-image pixels (the frame scaled by the returned factor). Used by
    ``find_baize`` and by tests that inspect why a frame failed.
    """
    _check_frame(frame_bgr)
    length, width = _check_size(size_mm)
    h0, w0 = frame_bgr.shape[:2]
    scale = min(1.0, params.work_width_px / float(w0))
    work = frame_bgr if scale == 1.0 else cv2.resize(frame_bgr, (int(round(w0 * scale)), int(round(h0 * scale))),
                                                     interpolation=cv2.INTER_AREA)
    edges, angle = edge_map(work, params.canny_low, params.canny_high)
    dilated = cv2.dilate(edges, np.ones((3, 3), np.uint8))
    lines = baize_lines.strong_lines(dilated, 4 * params.max_lines)
    info = {"lines": int(len(lines)), "quads": 0, "scale": scale}
    if len(lines) < 4:
        return [], scale, info
    fam_a, fam_b = baize_lines.families(lines, params.family_tolerance_deg)
    # Keep the lines that really run along edges of their own direction: a Hough peak that
    # only cuts across a band of parallel edges (rails, diamonds, markers) has little support.
    maps = []
    kept_families = []
    centre = np.array([(work.shape[1] - 1) / 2.0, (work.shape[0] - 1) / 2.0])
    for fam in (fam_a, fam_b):
        theta = float(np.angle(np.mean(np.exp(2j * lines[fam, 1]))) / 2.0) if len(fam) else 0.0
        oriented = baize_lines.oriented(edges, angle, theta)
        maps.append(oriented)
        if not len(fam):
            kept_families.append(fam)
            continue
        refit = baize_lines.refit_lines(lines[fam], baize_lines.oriented(edges, angle, theta, dilate=False))
        fam = np.arange(len(lines), len(lines) + len(refit))
        lines = np.vstack([lines, refit])
        if not len(fam):
            kept_families.append(fam)
            continue
        support = baize_lines.line_support(oriented, lines[fam])
        lines[fam, 2] = support  # from here on the third column is the oriented support
        keep = support >= max(params.min_short_side_frac * min(work.shape[:2]) * params.min_support,
                              params.line_support_ratio * support.max())
        rank = np.argsort(-support, kind="stable")
        # Refitted lines may have converged onto the same edge: keep the best-supported.
        off = baize_lines.offsets(lines[fam], centre)
        for a in rank:
            if keep[a]:
                same = (np.abs(off - off[a]) < 1.0) & (np.abs(np.sin(lines[fam, 1] - lines[fam[a], 1])) < np.sin(np.deg2rad(1.0)))
                same[a] = False
                keep &= ~same
        keep[rank[np.cumsum(keep[rank]) > params.max_lines // 2]] = False  # at most max_lines / 2 per family
        kept_families.append(fam[keep])
    fam_a, fam_b = kept_families
    info["families"] = (int(len(fam_a)), int(len(fam_b)))
    if len(fam_a) < 2 or len(fam_b) < 2:
        return [], scale, info
    epx = None if expected_px_per_mm is None else expected_px_per_mm * scale
    quads, aspect_err, symmetry = _quad_candidates(lines, fam_a, fam_b, work.shape[:2], length / width,
                                         (length, width), epx, params)
    info["quads"] = int(len(quads))
    cands = []
    chroma = _chromaticity(work)
    for quad, err, sym in zip(quads, aspect_err, symmetry):
        # Sides 0 and 2 lie on family-A lines, 1 and 3 on family-B lines.
        sup = [side_support(maps[i % 2], quad[i], quad[(i + 1) % 4]) for i in range(4)]
        c = order_corners(quad)
        area = 0.5 * abs(np.dot(c[:, 0], np.roll(c[:, 1], -1)) - np.dot(c[:, 1], np.roll(c[:, 0], -1)))
        scale_err = 0.0
        if epx is not None:
            side = np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1)
            ppm = ((side[0] + side[2]) / (2.0 * length) + (side[1] + side[3]) / (2.0 * width)) / 2.0
            scale_err = abs(float(np.log(ppm / epx)))
        if min(sup) < params.min_side_support:
            continue  # a side that is not an edge: a line that only cuts across others
        mismatch = _opposite_sides_mismatch(chroma, c, max(2.0, 0.006 * min(work.shape[:2])))
        cands.append(_Candidate(c, float(err), float(np.mean(sup)), float(area), scale_err, float(sym), mismatch))
    return cands, scale, info


# The weak-edge search's answer replaces a first one only when clearly more confident: its extra
# edges offer near-twins of the right rectangle (a cushion back where the nose is) that score
# about as well (a real rig's clip: 0.666 against 0.660 for the right one).
RETRY_MARGIN = 0.1
# Near-twin rectangles (a few px apart) scoring within this ratio of the best are told apart by
# the expected scale: their scores differ by the noise of the sides' colours (a real still: 0.010
# against 0.007 for one whose top side is the nose, 8 px further out, the right one).
TIE_RATIO = 0.5
# Up to three quarters of a side may be covered (an arm, a cue, a body leaning over the cushion)
# and the rest still be compared with the opposite side.
MISMATCH_QUANTILE = 0.25


def _chromaticity(frame_bgr: np.ndarray) -> np.ndarray:
    """(h, w, 3) float32 normalised colour b, g, r / (b + g + r): brightness taken out."""
    f = cv2.GaussianBlur(frame_bgr, (0, 0), 1.0).astype(np.float32) + 4.0
    return f / f.sum(axis=2, keepdims=True)


def _opposite_sides_mismatch(chroma: np.ndarray, corners: np.ndarray, band_px: float) -> float:
    """How differently the two sides of a quadrilateral's opposite edges look.

    A table is symmetric: just inside opposite sides of the nose rectangle lies the same
    cloth, just outside the same cushion. A mix of lines (one side's nose with the other
    side's rail edge) has cloth beyond one and wood beyond the other all along. Each side is
    sampled at 48 places along its middle 70 % (the bands just inside and just outside: six
    chromaticities); a side's colour is the median of its samples. The mismatch of a pair is
    the L1 distance of the two sides' colours or, when less, the ``MISMATCH_QUANTILE`` quantile
    of the L1 distances of one side's samples from the other side's colour (the lesser of the
    two ways round): a player's arm or cue over part of a cushion changes some samples of one
    side, not the rest, so the pair still matches where the cushion shows. Returns the larger
    over the two pairs.
    """
    centre = corners.mean(axis=0)
    sides = []
    for i in range(4):
        p0, p1 = corners[i], corners[(i + 1) % 4]
        u = (p1 - p0) / max(np.linalg.norm(p1 - p0), 1e-9)
        n = np.array([-u[1], u[0]])
        if n @ (p0 - centre) < 0:
            n = -n
        t = np.linspace(0.15, 0.85, 48)
        pts = p0[None, :] + t[:, None] * (p1 - p0)[None, :]
        out = []
        for sign in (-1.0, 1.0):
            q = pts + sign * band_px * n[None, :]
            out.append(cv2.remap(chroma, q[:, 0].astype(np.float32)[None], q[:, 1].astype(np.float32)[None],
                                 cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[0])
        sides.append(np.concatenate(out, axis=1))  # (48, 6)

    def one_way(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.quantile(np.abs(a - np.median(b, axis=0)).sum(axis=1), MISMATCH_QUANTILE))

    def pair(a: np.ndarray, b: np.ndarray) -> float:
        medians = float(np.abs(np.median(a, axis=0) - np.median(b, axis=0)).sum())
        return min(medians, one_way(a, b), one_way(b, a))

    return max(pair(sides[i], sides[i + 2]) for i in (0, 1))


def _score(c: _Candidate, params: BaizeParams) -> float:
    """Edge support times Gaussian penalties on the aspect error (sigma: half the tolerance),
    on the symmetry deviation and, when a scale is expected, on the scale error (sigma:
    ``scale_sigma``)."""
    return c.support * float(np.exp(-(2.0 * c.aspect_error / params.aspect_tolerance) ** 2
                                    - (c.scale_error / params.scale_sigma) ** 2 - (c.symmetry / 2.0) ** 2
                                    - (c.mismatch / params.mismatch_sigma) ** 2))


def _choose(cands: List[_Candidate], params: BaizeParams, inner_twin: bool = False) -> Optional[_Candidate]:
    good = [c for c in cands if c.support >= params.min_support and c.mismatch <= params.max_mismatch]
    if not good:
        return None
    best = max(good, key=lambda c: _score(c, params))
    top = _score(best, params)
    # A dark band along the noses has two edges a few pixels apart that fit almost equally
    # well. Between such near-twins the expected scale decides when there is one (it is
    # independent evidence); without it the inner rectangle wins (the simulator's convention:
    # a thin dark line belongs to the cushion).
    near = 0.025 * np.sqrt(best.area / 2.0)
    tied = [c for c in good if _score(c, params) >= TIE_RATIO * top and np.abs(c.corners - best.corners).max() <= near]
    # Told the camera's and the cushions' heights, the caller takes a seen nose to its foot by
    # perspective (``baize_bed``), and the inner twin, the foot itself, is the better fit.
    if not inner_twin and any(c.scale_error > 0.0 for c in tied):
        return min(tied, key=lambda c: (round(c.scale_error, 3), c.area))
    return min(tied, key=lambda c: c.area)


def find_baize(frame_bgr: np.ndarray, size_mm: Tuple[float, float], expected_px_per_mm: Optional[float] = None,
               params: BaizeParams = BaizeParams(), camera_height_mm: Optional[float] = None,
               cushion_height_mm: Optional[float] = None) -> BaizeGeometry:
    """The playing area in a frame (paper Procedure 1).

    frame_bgr: (h, w, 3) uint8 BGR, undistorted. size_mm: (length, width) of the playing area
    inside the cushion noses, mm. expected_px_per_mm: the scale the camera set-up implies,
    if known; candidates more than ``params.scale_tolerance`` off it are rejected.
    camera_height_mm, cushion_height_mm: the camera's height above the bed and the cushion
    noses' (both or neither): given, the corners are the noses' feet on the bed plane
    (``molt_core.baize.bed``), the plane the geometry maps; without them, the seen noses.
    Returns a BaizeGeometry with corners in frame pixels, clockwise from the top-left with
    corners[0] -> corners[1] along a long side, and a confidence in [0, 1].
    Raises BaizeNotFound when no quadrilateral fits.

    A blurred, noisy or low-contrast frame (a dark cloth against a dark cushion) may leave a
    side's edge under Canny's thresholds: when nothing is found, or only with a confidence
    under ``params.retry_below_confidence``, the search is run again with the thresholds times
    ``params.weak_edge_factor``, and its answer kept when clearly more confident.
    """
    if (camera_height_mm is None) != (cushion_height_mm is None):
        raise ValueError("camera_height_mm and cushion_height_mm go together: give both or neither, got "
                         f"{camera_height_mm!r} and {cushion_height_mm!r}")
    if camera_height_mm is not None and not (0.0 <= float(cushion_height_mm) < 0.5 * float(camera_height_mm)):
        raise ValueError(f"cushion_height_mm={cushion_height_mm} must be in [0, camera_height_mm / 2 = "
                         f"{0.5 * float(camera_height_mm):g})")
    first: Optional[BaizeGeometry] = None
    failure: Optional[BaizeNotFound] = None
    try:
        first = _find_once(frame_bgr, size_mm, expected_px_per_mm, params, camera_height_mm, cushion_height_mm)
    except BaizeNotFound as exc:
        failure = exc
    if (first is not None and first.confidence >= params.retry_below_confidence) or params.weak_edge_factor >= 1.0:
        if first is None:
            raise failure
        return first
    weak = replace(params, canny_low=params.canny_low * params.weak_edge_factor,
                   canny_high=params.canny_high * params.weak_edge_factor)
    try:
        second = _find_once(frame_bgr, size_mm, expected_px_per_mm, weak, camera_height_mm, cushion_height_mm)
    except BaizeNotFound:
        second = None
    if second is not None and second.confidence >= params.retry_min_confidence and (
            first is None or second.confidence >= first.confidence + RETRY_MARGIN):
        return second
    if first is None:
        raise failure
    return first


def _find_once(frame_bgr: np.ndarray, size_mm: Tuple[float, float], expected_px_per_mm: Optional[float],
               params: BaizeParams, camera_height_mm: Optional[float],
               cushion_height_mm: Optional[float]) -> BaizeGeometry:
    """``find_baize`` at one set of edge thresholds."""
    cands, scale, info = find_baize_candidates(frame_bgr, size_mm, expected_px_per_mm, params)
    length, width = _check_size(size_mm)
    h0, w0 = frame_bgr.shape[:2]
    if not cands:
        raise BaizeNotFound(
            f"no baize found in the {w0}x{h0} frame: {info['lines']} straight lines, {info['quads']} quadrilaterals "
            f"with the aspect {length / width:.3f} (+/-{params.aspect_tolerance:.1%}) of a {length:g} x {width:g} mm baize"
            + ("" if expected_px_per_mm is None else f" at {expected_px_per_mm:.3f} px/mm (+/-{params.scale_tolerance:.0%})"))
    chosen = _choose(cands, params, inner_twin=camera_height_mm is not None)
    if chosen is None:
        top = max(c.support for c in cands)
        if top >= params.min_support:
            least = min(c.mismatch for c in cands if c.support >= params.min_support)
            raise BaizeNotFound(
                f"no baize found in the {w0}x{h0} frame: {len(cands)} quadrilaterals have the baize's shape but on "
                f"each some side does not look like its opposite side (chromaticity mismatch {least:.2f} > "
                f"{params.max_mismatch:.2f}: something covers a cushion, or a rail edge pairs with a nose)")
        raise BaizeNotFound(
            f"no baize found in the {w0}x{h0} frame: {len(cands)} quadrilaterals have the baize's shape but the best "
            f"has only {top:.0%} of its sides on edges (need {params.min_support:.0%})")
    window = max(3.0, 1.5 / scale + 1.5)
    gradients = colour_gradients(frame_bgr)
    refined, residual_px = refine_corners(frame_bgr, chosen.corners / scale, window_px=window, gradients=gradients)
    # The shadow band's inner edge is the nose's near-twin; the band is cloth: go on to the nose.
    # Done on the refined sides (the chosen lines may be a pixel or two off their edges).
    refined = order_corners(refined)
    if camera_height_mm is not None and cushion_height_mm is not None:
        refined, _ = to_bed_plane(frame_bgr, refined, float(cushion_height_mm) / float(camera_height_mm))
        refined = snap_to_falling_edges(frame_bgr, refined)
    else:
        expanded = expand_over_shadow(frame_bgr, refined, params.shadow_band_frac, (length, width),
                                      expected_px_per_mm)
        if np.abs(expanded - refined).max() > 0.5:
            refined, residual_px = refine_corners(frame_bgr, expanded, window_px=window, gradients=gradients)
    aspect_term = float(np.exp(-(chosen.aspect_error / params.aspect_tolerance) ** 2))
    fit_term = float(np.exp(-max(0.0, residual_px - 0.5)))
    # Opposite sides that do not look alike (an arm over a cushion, a rail edge paired with a
    # nose) make any answer doubtful.
    match_term = float(np.exp(-(chosen.mismatch / params.max_mismatch) ** 2))
    confidence = float(np.clip(chosen.support * (0.5 + 0.5 * aspect_term) * fit_term * match_term, 0.0, 1.0))
    ordered = order_corners(refined)
    return BaizeGeometry(tuple(map(tuple, ordered.tolist())), (length, width), confidence)
