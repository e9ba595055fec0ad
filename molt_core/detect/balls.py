"""Ball detection and colour identification (paper Procedure 2).

``detect_balls`` finds every ball on the baize of one frame:

1. Derivatives: per-channel Sobel gradients and Canny edges of the baize region (every colour
   channel, so a green ball on a green cloth still has edges).
2. Circle detection: a fixed-radius gradient Hough transform at the radius the table scale
   implies (``geom.px_per_mm() * radius_mm``, within ``radius_tolerance``): every edge pixel
   votes along its gradient, both ways, at that distance (``molt_core.detect.kernels``).
   Peaks are kept when enough of the circle (``min_circle_support``) has radial edges.
3. Sub-pixel centres: the ball's silhouette is located along rays from the peak (the
   gradient maximum across the edge, to a quarter pixel and a parabola) and a circle is
   fitted to it with outliers (shadows, neighbours, highlights) rejected.
4. HSV voting: the fraction of a central disc's pixels inside each colour's HSV ranges;
   the best colour wins when its fraction is large enough.
5. False circles are discarded: outside the playing area, no colour, or a ring just outside
   the circle of the same colour (the inside of a pocket, a shadow, a patch of a rail);
   two detections are never closer than ``min_separation`` radii (the better one stays).
6. Balls inside a cluster of their own colour (a rack of reds), which steps 2 and 5 miss,
   are looked for where touching balls leave room for them (``molt_core.detect.rack``).
7. Balls found by their lit cap (``molt_core.detect.cap``): a detection of the cloth's colour
   (a green on a green baize) without one ranks below those with one, and when the game's set
   is short of a colour, caps voting it away from every ball are added.

``identify_balls`` turns detections into ball ids, checking counts against the modality.
All pixel coordinates are in the frame as given ((0, 0) is the centre of the top-left pixel).
"""
from dataclasses import dataclass, replace
from typing import Dict, List, Sequence, Tuple

import cv2
import numpy as np

from molt_core.detect.cap import CAP_MIN, between_caps, cap_candidates, cap_strength, lightness_dog
from molt_core.detect.colour import in_ranges, vote_colours
from molt_core.detect.kernels import dominant_gradient, hough_votes
from molt_core.detect.rack import surrounded_balls
from molt_core.detect.refine import refine_centres
from molt_core.geometry import BaizeGeometry
from molt_core.table import PAPER_HSV, HsvRange, Modality

__all__ = ["Detection", "DetectionParams", "TooFewBalls", "detect_balls", "identify_balls"]


CAP_OTHER_SHARE = 0.4  # a cap added for a colour not the cloth's: its disc's least share in that colour
# a detection of the cloth's colour scoring this (its circle all round: a drawn blue ball on a blue
# cloth, 0.9 and up) is a ball with or without a cap; the independent renders' false greens on a
# cushion's shadow and on the baulk line's D scored 0.56 and 0.49, their true green 0 (no edges)
CLOTH_SURE = 0.7


class TooFewBalls(ValueError):
    """Fewer balls were found than the modality needs; the message gives the counts."""


@dataclass(frozen=True)
class Detection:
    """One ball seen in a frame: sub-pixel centre and radius in frame pixels, colour name,
    a score in [0, 1] (circle support times colour agreement), and the colour votes
    (colour, fraction of the central disc in its ranges), best first."""

    x_px: float
    y_px: float
    radius_px: float
    colour: str
    score: float
    colour_votes: Tuple[Tuple[str, float], ...] = ()


@dataclass(frozen=True)
class DetectionParams:
    """How balls are detected. Radii and distances are in units of the expected ball radius.

    radius_tolerance: relative range of radii voted for. min_circle_support: least fraction
    of the circle's 48 sectors holding a radial edge. disc_frac: radius of the colour-voting
    disc. min_colour_fraction: least share of that disc in the winning colour. min_score:
    least product of circle support and colour share (a pocket's rim scores about 0.35).
    ring_max_same_colour: a ring (ring_inner..ring_outer radii) more than this share in the
    candidate's own colour marks a pocket, shadow or rail, not a ball (1.0 turns it off);
    for a colour that most of the cloth matches (a green ball on a green baize) that test
    says nothing and min_support_cloth_colour applies instead.
    min_separation: least centre distance between two detections. max_outside: how far
    (radii) a centre may lie outside the baize polygon (balls in the pocket jaws).
    work_radius_px: circles are searched on a copy shrunk so that a ball's radius is about
    this (never enlarged). refine: sub-pixel circle fit. surrounded: also look for balls
    touched all round by balls of their colour (inside a rack; ``molt_core.detect.rack``).
    paper_hsv: use the paper's HSV ranges (PAPER_HSV) for the colours it defines instead of
    the modality's.
    """

    radius_tolerance: float = 0.15
    n_radii: int = 5
    canny_low: float = 20.0
    canny_high: float = 45.0
    min_peak_fraction: float = 0.15
    min_circle_support: float = 0.3
    disc_frac: float = 0.7
    min_colour_fraction: float = 0.3
    min_score: float = 0.45
    ring_inner: float = 1.2
    ring_outer: float = 1.45
    ring_max_same_colour: float = 0.97
    min_support_cloth_colour: float = 0.5
    min_separation: float = 1.6
    max_outside: float = 0.3
    max_candidates: int = 400
    work_radius_px: float = 8.0
    refine: bool = True
    paper_hsv: bool = False
    surrounded: bool = True
    caps: bool = True

    def __post_init__(self) -> None:
        checks = (("radius_tolerance", self.radius_tolerance, 0.0, 0.5), ("n_radii", self.n_radii, 1, 15),
                  ("canny_low", self.canny_low, 1.0, 500.0), ("canny_high", self.canny_high, 1.0, 1000.0),
                  ("min_peak_fraction", self.min_peak_fraction, 0.0, 1.0),
                  ("min_circle_support", self.min_circle_support, 0.0, 1.0), ("disc_frac", self.disc_frac, 0.2, 1.0),
                  ("min_colour_fraction", self.min_colour_fraction, 0.0, 1.0),
                  ("min_score", self.min_score, 0.0, 1.0), ("ring_inner", self.ring_inner, 1.0, 3.0),
                  ("ring_outer", self.ring_outer, 1.0, 4.0), ("ring_max_same_colour", self.ring_max_same_colour, 0.0, 1.0),
                  ("min_support_cloth_colour", self.min_support_cloth_colour, 0.0, 1.0),
                  ("min_separation", self.min_separation, 0.5, 2.5), ("max_outside", self.max_outside, -2.0, 2.0),
                  ("max_candidates", self.max_candidates, 1, 10000),
                  ("work_radius_px", self.work_radius_px, 3.0, 200.0))
        for name, value, lo, hi in checks:
            if not (lo <= value <= hi):
                raise ValueError(f"DetectionParams.{name}={value} must be in [{lo}, {hi}]")
        if self.canny_low > self.canny_high:
            raise ValueError(f"DetectionParams.canny_low={self.canny_low} must not exceed canny_high={self.canny_high}")
        if self.ring_inner >= self.ring_outer:
            raise ValueError(f"DetectionParams.ring_inner={self.ring_inner} must be below ring_outer={self.ring_outer}")

    @classmethod
    def paper(cls) -> "DetectionParams":
        """The paper-faithful variant: the paper's HSV ranges, integer Hough centres (no
        sub-pixel refinement), and colour voting as the only false-circle test besides the
        playing area (no same-colour ring test)."""
        return cls(refine=False, paper_hsv=True, ring_max_same_colour=1.0, surrounded=False, caps=False)


def _hsv_ranges(modality: Modality, params: DetectionParams) -> Dict[str, Tuple[HsvRange, ...]]:
    out = {}
    for name in modality.colour_names():
        if params.paper_hsv and name in PAPER_HSV:
            out[name] = PAPER_HSV[name]
        else:
            out[name] = modality.colours[name].hsv_ranges
    return out


def _edges_and_directions(roi: np.ndarray, params: DetectionParams, allowed: np.ndarray):
    """Edges of a BGR region and the gradient of its strongest colour channel.

    Returns (pts (N, 5) float32 rows x, y, ux, uy, 1 of the edge pixels with their unit
    gradient direction; edges (h, w) bool; gx, gy (h, w) float32: at each pixel the Sobel
    gradient of the channel where it is largest, intensity units per px).
    """
    blurred = cv2.GaussianBlur(roi, (0, 0), 0.8)
    edges = np.zeros(roi.shape[:2], np.uint8)
    for channel in cv2.split(blurred):
        edges |= cv2.Canny(channel, params.canny_low, params.canny_high, L2gradient=True)
    gx3 = cv2.Sobel(blurred, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    gy3 = cv2.Sobel(blurred, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    gx, gy = dominant_gradient(gx3, gy3)
    edges = (edges > 0) & allowed
    ys, xs = np.nonzero(edges)
    ex, ey = gx[ys, xs], gy[ys, xs]
    norm = np.sqrt(ex * ex + ey * ey)
    good = norm > 1e-6
    pts = np.column_stack([xs[good], ys[good], ex[good] / norm[good], ey[good] / norm[good], np.ones(np.count_nonzero(good))])
    return pts.astype(np.float32), edges, gx, gy


def _circle_support(edges: np.ndarray, gx: np.ndarray, gy: np.ndarray, cx: np.ndarray, cy: np.ndarray,
                    radius: float, tol: float, sectors: int = 48) -> np.ndarray:
    """(M,) fraction of angular sectors holding an edge pixel within radius * (1 +- tol) of
    the centre whose gradient points within 35 degrees of the radial direction."""
    h, w = edges.shape
    ang = (np.arange(sectors) + 0.5) * 2.0 * np.pi / sectors
    rs = np.arange(radius * (1.0 - tol) - 0.5, radius * (1.0 + tol) + 0.75, 0.5)
    ex, ey = np.cos(ang), np.sin(ang)
    xi = np.clip(np.round(cx[:, None, None] + rs[None, None, :] * ex[None, :, None]).astype(int), 0, w - 1)
    yi = np.clip(np.round(cy[:, None, None] + rs[None, None, :] * ey[None, :, None]).astype(int), 0, h - 1)
    g_x, g_y = gx[yi, xi], gy[yi, xi]  # (M, S, K)
    radial = np.abs(g_x * ex[None, :, None] + g_y * ey[None, :, None])
    hit = edges[yi, xi] & (radial * radial >= 0.671 * (g_x * g_x + g_y * g_y) + 1e-12)  # cos(35 deg)^2
    return hit.any(axis=2).mean(axis=1)


def detect_balls(frame_bgr: np.ndarray, geom: BaizeGeometry, modality: Modality,
                 params: DetectionParams = DetectionParams()) -> List[Detection]:
    """Every ball on the baize of one frame (paper Procedure 2), best score first.

    frame_bgr: (h, w, 3) uint8 BGR, the frame the geometry refers to. geom: the playing area.
    modality: ball sizes and colours (``modality.colours[c].hsv_ranges``). Returns Detections
    in frame pixels with colours among the modality's; counts are not limited here (see
    ``identify_balls``).
    """
    if not isinstance(frame_bgr, np.ndarray) or frame_bgr.ndim != 3 or frame_bgr.shape[2] != 3 or frame_bgr.dtype != np.uint8:
        raise ValueError(f"frame_bgr must be an (h, w, 3) uint8 BGR array, got {getattr(frame_bgr, 'shape', None)} "
                         f"{getattr(frame_bgr, 'dtype', None)}")
    if not isinstance(geom, BaizeGeometry):
        raise ValueError(f"geom must be a BaizeGeometry, got {type(geom).__name__}")
    radius_mm = float(np.mean([b.radius_mm for b in modality.balls]))
    radius = geom.px_per_mm() * radius_mm
    if not (1.5 <= radius <= 200.0):
        raise ValueError(f"the baize scale ({geom.px_per_mm():.4f} px/mm) gives a ball radius of {radius:.2f} px; "
                         f"detection needs 1.5 to 200 px")
    h, w = frame_bgr.shape[:2]
    corners = geom.corners()
    margin = int(np.ceil(2.0 * radius)) + 2
    x0 = max(0, int(np.floor(corners[:, 0].min())) - margin)
    y0 = max(0, int(np.floor(corners[:, 1].min())) - margin)
    x1 = min(w, int(np.ceil(corners[:, 0].max())) + margin + 1)
    y1 = min(h, int(np.ceil(corners[:, 1].max())) + margin + 1)
    if x1 - x0 < 4 * radius or y1 - y0 < 4 * radius:
        raise ValueError(f"the baize {corners.round(1).tolist()} lies (mostly) outside the {w}x{h} frame")
    roi = np.ascontiguousarray(frame_bgr[y0:y1, x0:x1])
    local = corners - np.array([x0, y0], float)
    poly = local.astype(np.float32).reshape(-1, 1, 2)
    # Circles are found on a copy where the ball radius is about work_radius_px (large
    # frames are shrunk); centres are refined and colours voted at full resolution.
    scale = min(1.0, params.work_radius_px / radius)
    work = roi if scale == 1.0 else cv2.resize(roi, (max(8, int(round(roi.shape[1] * scale))),
                                                     max(8, int(round(roi.shape[0] * scale)))),
                                               interpolation=cv2.INTER_AREA)
    sx, sy = work.shape[1] / roi.shape[1], work.shape[0] / roi.shape[0]
    rw = radius * (sx + sy) / 2.0
    allowed = np.zeros(work.shape[:2], np.uint8)
    grown = _grow(local, radius * max(params.max_outside, 0.0) + 1.0) * np.array([sx, sy])
    cv2.fillConvexPoly(allowed, np.round(grown * 16).astype(np.int32), 1, lineType=cv2.LINE_8, shift=4)
    pts, edges, gx, gy = _edges_and_directions(work, params, allowed > 0)
    tol = params.radius_tolerance
    radii = rw * (np.linspace(1.0 - tol, 1.0 + tol, params.n_radii) if params.n_radii > 1 else np.ones(1))
    acc = hough_votes(pts, radii, work.shape[:2])
    sigma = max(1.0, 0.1 * rw)
    acc = cv2.GaussianBlur(acc, (0, 0), sigma)
    ideal = rw / sigma ** 2 * float(np.sum(np.exp(-0.5 * ((radii - rw) / sigma) ** 2)))
    wx, wy = _peaks(acc, params.min_peak_fraction * ideal, 1.2 * rw, params.max_candidates)
    ranges = _hsv_ranges(modality, params)
    ring = (params.ring_inner, params.ring_outer)
    sup_tol = max(tol, 0.1)
    # A cheap screen at the integer peaks keeps refinement for plausible balls only.
    if len(wx):
        _, fr, _ = vote_colours(roi, ranges, wx / sx, wy / sy, radius, params.disc_frac, ring)
        support = _circle_support(edges, gx, gy, wx, wy, rw, sup_tol)
        plausible = ((fr.max(axis=1) >= 0.5 * params.min_colour_fraction) & (support >= 0.8 * params.min_circle_support)
                     & (fr.max(axis=1) * support >= 0.6 * params.min_score))
        wx, wy = wx[plausible], wy[plausible]
    if params.refine and len(wx):
        wx, wy = _subpixel_peak(acc, wx.astype(int), wy.astype(int))
        # (x + 0.5) / s - 0.5 maps pixel centres between the two resolutions.
        cx, cy, rr, _ = refine_centres(roi, (wx + 0.5) / sx - 0.5, (wy + 0.5) / sy - 0.5, radius)
    else:
        cx, cy, rr = (wx + 0.5) / sx - 0.5, (wy + 0.5) / sy - 0.5, np.full(len(wx), radius)
    inside = np.array([cv2.pointPolygonTest(poly, (float(x), float(y)), True) >= -params.max_outside * radius
                       for x, y in zip(cx, cy)], bool) if len(cx) else np.zeros(0, bool)
    cx, cy, rr = cx[inside], cy[inside], rr[inside]
    support = (_circle_support(edges, gx, gy, (cx + 0.5) * sx - 0.5, (cy + 0.5) * sy - 0.5, rw, sup_tol)
               if len(cx) else np.zeros(0))
    playing = np.zeros(roi.shape[:2], np.uint8)
    cv2.fillConvexPoly(playing, np.round(local * 16).astype(np.int32), 1, lineType=cv2.LINE_8, shift=4)
    names, fr, ring_same = vote_colours(roi, ranges, cx, cy, radius, params.disc_frac, ring, playing > 0)
    baize_like = _baize_like_colours(roi, local, radius, ranges)
    cands = []
    for i in range(len(cx)):
        j = int(np.argmax(fr[i])) if len(names) else -1
        if j < 0 or fr[i, j] < params.min_colour_fraction or support[i] < params.min_circle_support:
            continue
        if names[j] in baize_like:
            # A ball the colour of the cloth (a green on a green baize): colour says nothing
            # and its ring is cloth-coloured too, so the circle alone must carry it.
            if support[i] < params.min_support_cloth_colour:
                continue
        elif ring_same[i] > params.ring_max_same_colour:
            continue
        votes = tuple(sorted(((names[q], round(float(fr[i, q]), 4)) for q in range(len(names)) if fr[i, q] > 0.0),
                             key=lambda t: -t[1]))
        score = float(support[i] * fr[i, j])
        if score < params.min_score:
            continue
        cands.append(Detection(float(cx[i] + x0), float(cy[i] + y0), float(rr[i]), names[j], score, votes))
    kept = _non_overlapping(cands, params.min_separation * radius)
    if params.surrounded and params.refine:
        kept += _surrounded(roi, ranges, kept, (x0, y0), radius, params, edges, gx, gy, (sx, sy), rw, sup_tol,
                            playing > 0)
    if params.caps:
        kept = _by_caps(roi, kept, baize_like, modality, ranges, radius, (x0, y0), playing > 0, params)
    return kept


def _by_caps(roi, kept: List[Detection], colours: Tuple[str, ...], modality: Modality, ranges,
             radius: float, origin, playing: np.ndarray, params: DetectionParams) -> List[Detection]:
    """Step 7 of the module docstring: detections of the cloth's colours (``colours``) without a
    lit cap, unless they score CLOTH_SURE, at half their score; for each colour the set is short of (counting, of the cloth's
    colours, those with a cap), the strongest caps voting that colour first with at least
    min_colour_fraction (CAP_OTHER_SHARE for the colours not the cloth's, whose edges the circle
    search does see), away from every other ball, added, scored by colour share times cap
    strength (CAP_MIN twice over counts full)."""
    x0, y0 = origin
    ld = lightness_dog(roi, radius)
    kept = _off_seams(roi, kept, ranges, radius, origin, playing, ld)
    out: List[Detection] = []
    capped: Dict[str, int] = {}
    for d in kept:
        if d.colour in colours:
            if d.score >= CLOTH_SURE or \
                    cap_strength(roi, np.array([d.x_px - x0]), np.array([d.y_px - y0]), radius, ld)[0] > 0.0:
                capped[d.colour] = capped.get(d.colour, 0) + 1
            else:
                out.append(replace(d, score=0.5 * d.score))
                continue
        out.append(d)
    want = modality.count_by_colour()
    for d in out:
        if d.colour not in colours:
            capped[d.colour] = capped.get(d.colour, 0) + 1
    short = {c: want[c] - capped.get(c, 0) for c in want if want[c] > capped.get(c, 0)}
    if not short:
        return out
    allowed = playing.copy()
    h, w = allowed.shape
    yy, xx = np.ogrid[0:h, 0:w]
    for d in kept:
        allowed &= (xx - (d.x_px - x0)) ** 2 + (yy - (d.y_px - y0)) ** 2 >= (params.min_separation * radius) ** 2
    cx, cy, s = cap_candidates(roi, radius, allowed, ld)
    if not len(cx):
        return out
    names, fr, _ = vote_colours(roi, ranges, cx, cy, radius, params.disc_frac, (params.ring_inner, params.ring_outer))
    rx, ry, _, ok = refine_centres(roi, cx, cy, radius) if params.refine else (cx, cy, None, np.zeros(len(cx), bool))
    moved = np.hypot(rx - cx, ry - cy) <= 0.5 * radius
    for c, n in short.items():
        j = names.index(c)
        least = params.min_colour_fraction if c in colours else max(params.min_colour_fraction, CAP_OTHER_SHARE)
        good = [i for i in np.argsort(-(fr[:, j] * s), kind="stable") if fr[i, j] >= least
                and int(np.argmax(fr[i])) == j][:n]
        for i in good:
            x, y = (rx[i], ry[i]) if ok[i] and moved[i] else (cx[i], cy[i])
            votes = tuple(sorted(((names[q], round(float(fr[i, q]), 4)) for q in range(len(names)) if fr[i, q] > 0.0),
                                 key=lambda t: -t[1]))
            out.append(Detection(float(x + x0), float(y + y0), float(radius), c,
                                 float(fr[i, j] * min(1.0, s[i] / (2.0 * CAP_MIN))), votes))
    return out


def _off_seams(roi, kept: List[Detection], ranges, radius: float, origin, playing: np.ndarray, ld) -> List[Detection]:
    """``kept`` without the circles found in the seams between balls (``detect_cap.between_caps``),
    the caps of each detection's colour (their central disc's winning vote) counted."""
    cx, cy, _ = cap_candidates(roi, radius, playing, ld)
    if len(cx) < 2 or not kept:
        return kept
    x0, y0 = origin
    names, fr, _ = vote_colours(roi, ranges, cx, cy, radius, 0.7, (1.2, 1.45))
    cap_colour = np.array([names[int(np.argmax(v))] for v in fr])
    dxy = np.array([(d.x_px - x0, d.y_px - y0) for d in kept])
    capped = cap_strength(roi, dxy[:, 0], dxy[:, 1], radius, ld) > 0.0
    drop = np.zeros(len(kept), bool)
    for c in {d.colour for d in kept}:
        mine = np.array([d.colour == c for d in kept])
        sel = cap_colour == c
        drop[mine] = between_caps(dxy[mine], capped[mine], np.column_stack([cx[sel], cy[sel]]), radius)
    return [d for d, gone in zip(kept, drop) if not gone]


def _surrounded(roi, ranges, kept: List[Detection], origin, radius: float, params: DetectionParams,
                edges, gx, gy, work_scale, rw: float, sup_tol: float, playing: np.ndarray) -> List[Detection]:
    """Balls inside clusters of their own colour (``molt_core.detect.rack``), as Detections
    scored like the others (circle support on the work copy times colour share)."""
    x0, y0 = origin
    sx, sy = work_scale
    found = [(d.x_px - x0, d.y_px - y0, d.colour) for d in kept]
    extra = surrounded_balls(roi, ranges, found, radius, params.min_separation, params.disc_frac, playing)
    out = []
    for x, y, r, colour, share in extra:
        support = float(_circle_support(edges, gx, gy, np.array([(x + 0.5) * sx - 0.5]), np.array([(y + 0.5) * sy - 0.5]),
                                        rw, sup_tol)[0])
        out.append(Detection(float(x + x0), float(y + y0), float(r), colour, support * share, ((colour, round(share, 4)),)))
    return out


def _baize_like_colours(roi: np.ndarray, corners: np.ndarray, radius: float,
                        ranges: Dict[str, Tuple[HsvRange, ...]]) -> Tuple[str, ...]:
    """Colours whose ranges hold most of the cloth: a grid of pixels inside the baize."""
    c = np.asarray(corners, float)
    centre = c.mean(axis=0)
    inner = centre + (c - centre) * 0.9
    u = np.linspace(0.05, 0.95, 40)
    a, b = np.meshgrid(u, u)
    top = inner[0] + a[..., None] * (inner[1] - inner[0])
    bottom = inner[3] + a[..., None] * (inner[2] - inner[3])
    pts = (top + b[..., None] * (bottom - top)).reshape(-1, 2)
    xi = np.clip(np.round(pts[:, 0]).astype(int), 0, roi.shape[1] - 1)
    yi = np.clip(np.round(pts[:, 1]).astype(int), 0, roi.shape[0] - 1)
    hsv = cv2.cvtColor(np.ascontiguousarray(roi[yi, xi][None]), cv2.COLOR_BGR2HSV)
    return tuple(name for name, rs in ranges.items() if in_ranges(hsv, rs).mean() > 0.5)


def _peaks(acc: np.ndarray, threshold: float, min_dist_px: float, limit: int) -> Tuple[np.ndarray, np.ndarray]:
    """Local maxima (3x3) of the accumulator above threshold, strongest first, none closer
    than min_dist_px to a stronger one; at most ``limit``. Returns x, y (K,) float64."""
    local = (acc >= cv2.dilate(acc, np.ones((3, 3), np.uint8))) & (acc >= threshold)
    ys, xs = np.nonzero(local)
    order = np.argsort(-acc[ys, xs], kind="stable")[:8 * limit]
    xs, ys = xs[order].astype(np.float64), ys[order].astype(np.float64)
    alive = np.ones(len(xs), bool)
    kept: List[int] = []
    d2 = min_dist_px * min_dist_px
    for k in range(len(xs)):
        if not alive[k]:
            continue
        kept.append(k)
        if len(kept) >= limit:
            break
        alive[k + 1:] &= (xs[k + 1:] - xs[k]) ** 2 + (ys[k + 1:] - ys[k]) ** 2 >= d2
    return xs[kept], ys[kept]


def _non_overlapping(cands: List[Detection], min_dist_px: float) -> List[Detection]:
    """Greedy by score: a detection closer than min_dist_px to a better one is dropped."""
    kept: List[Detection] = []
    for d in sorted(cands, key=lambda d: -d.score):
        if all((d.x_px - k.x_px) ** 2 + (d.y_px - k.y_px) ** 2 >= min_dist_px ** 2 for k in kept):
            kept.append(d)
    return kept


def _grow(corners: np.ndarray, by_px: float) -> np.ndarray:
    """The quadrilateral moved outwards by about ``by_px`` along its corner bisectors."""
    centre = corners.mean(axis=0)
    d = corners - centre
    n = np.linalg.norm(d, axis=1, keepdims=True)
    return centre + d * (n + by_px * 1.4142) / np.maximum(n, 1e-9)


def _subpixel_peak(acc: np.ndarray, px: np.ndarray, py: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Parabolic interpolation of accumulator maxima along x and y."""
    h, w = acc.shape
    xl, xr = np.clip(px - 1, 0, w - 1), np.clip(px + 1, 0, w - 1)
    yu, yd = np.clip(py - 1, 0, h - 1), np.clip(py + 1, 0, h - 1)
    c = acc[py, px].astype(np.float64)

    def step(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        den = a - 2.0 * c + b
        return np.where(np.abs(den) > 1e-12, 0.5 * (a - b) / np.where(np.abs(den) > 1e-12, den, 1.0), 0.0)

    dx = np.clip(step(acc[py, xl].astype(np.float64), acc[py, xr].astype(np.float64)), -0.5, 0.5)
    dy = np.clip(step(acc[yu, px].astype(np.float64), acc[yd, px].astype(np.float64)), -0.5, 0.5)
    return px + dx, py + dy


def identify_balls(dets: Sequence[Detection], modality: Modality) -> List[Tuple[str, Detection]]:
    """Ball ids for detections, by colour, with counts checked against the modality.

    More detections of a colour than the set has: the best-scoring are kept; each of the
    others may fill a colour the set is still short of when it voted for that colour with
    at least half its winning share. Ids of a colour with several balls go in reading order
    (y, then x). Returns (ball id, Detection) in the modality's ball order. Raises
    TooFewBalls when fewer than ``modality.min_balls`` balls remain.
    """
    wanted = modality.count_by_colour()
    by_colour: Dict[str, List[Detection]] = {c: [] for c in wanted}
    surplus: List[Detection] = []
    for d in sorted(dets, key=lambda d: -d.score):
        if d.colour not in wanted:
            raise ValueError(f"detection colour {d.colour!r} is not in the {modality.name} set "
                             f"({', '.join(wanted)})")
        if len(by_colour[d.colour]) < wanted[d.colour]:
            by_colour[d.colour].append(d)
        else:
            surplus.append(d)
    for d in surplus:
        top = max([v for _, v in d.colour_votes], default=0.0)
        for name, share in d.colour_votes:
            if name != d.colour and name in wanted and len(by_colour[name]) < wanted[name] and share >= 0.5 * top:
                by_colour[name].append(Detection(d.x_px, d.y_px, d.radius_px, name, d.score * share / max(top, 1e-9),
                                                 d.colour_votes))
                break
    out: List[Tuple[str, Detection]] = []
    for colour, found in by_colour.items():
        ids = [b.id for b in modality.balls if b.colour == colour]
        for ball_id, d in zip(ids, sorted(found, key=lambda d: (d.y_px, d.x_px))):
            out.append((ball_id, d))
    if len(out) < modality.min_balls:
        counts = ", ".join(f"{c} {len(by_colour[c])}/{wanted[c]}" for c in wanted)
        raise TooFewBalls(f"found {len(out)} balls but the {modality.name} modality needs at least "
                          f"{modality.min_balls} (found/expected by colour: {counts})")
    order = {b.id: i for i, b in enumerate(modality.balls)}
    out.sort(key=lambda t: order[t[0]])
    return out
