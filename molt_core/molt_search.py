"""Shipped MOLT search kernels: shared-pass window scoring and sub-pixel refinement.

Private to the tracker. The paper's populations stay the search mechanism; what changes is how a
tracker's window is scored and what happens after the best window is chosen:

- The frame is binned only where a population can reach: a summed-area table (SAT) of the
  ball's model bins is built once over the population's search box (``build_sat``), so every
  window costs four reads per model bin, whatever the number of trackers. Trackers landing on the
  same pixel share one evaluation (``memo``).
- Integer histograms count only the bins present in the ball's model (at most ``K_MAX``), plus
  one "streak" channel: the bins a motion-blurred image of this ball falls in (its colours mixed
  with the baize's), which scores a ball whose blur has washed its colour out.
- ``refine_centre`` replaces the integer window centre by a sub-pixel one: the weighted centroid of
  the ball-colour likelihood over a disc (a capsule along the streak for a blurred ball), pixels
  nearer another ball excluded, so touching balls split along their tangent.

SAT layout: ``sat`` (H + 1, W + 1, C) int32 scratch, used over a box with its own origin:
``sat[j + 1, i + 1, c]`` counts channel c over box pixels [0..j] x [0..i].
"""
import math

import numpy as np
from numba import njit

from molt_core.molt_kernels import N_BINS, disc_table, lut_bin, rng_next

K_MAX = 6          # model bins counted per ball
C_MAX = K_MAX + 1  # plus the "not baize" channel

# tabs[b, row, :] rows (float64, N_BINS wide)
T_SQRTP = 0   # sqrt of the model probability of channel j (j < k), zero beyond
T_SLOT = 1    # bin -> model channel (0..k-1) or -1
T_LIKE = 2    # bin -> ball-colour likelihood against the baize, 0..1 (refinement weight)
T_STREAK = 3  # bin -> 1 if a motion-blurred streak of the ball (its colours mixed with the
              # baize's) lands in it and the bin is not a baize colour, else 0
N_TAB = 4

# The shipped populations draw offsets from a fixed table of points uniform in the unit disc,
# indexed by the seeded generator: one draw a tracker instead of a rejection loop.
DISC_BITS = 13
DISC_MASK = (1 << DISC_BITS) - 1
DISC = disc_table(1 << DISC_BITS)


@njit(cache=True, nogil=True)
def build_sat(frame, lut, tab, k, x0, y0, x1, y1, sat):
    """Fill sat over the box [x0, x1) x [y0, y1) with counts of the k model channels and streak.

    tab: (N_TAB, N_BINS) float64 tables of one ball. Channel k counts the streak bins.
    """
    bw = x1 - x0
    bh = y1 - y0
    for c in range(k + 1):
        for i in range(bw + 1):
            sat[0, i, c] = 0
    acc = np.zeros(C_MAX, np.int32)
    for j in range(bh):
        for c in range(k + 1):
            acc[c] = 0
        sat[j + 1, 0, :k + 1] = 0
        y = y0 + j
        for i in range(bw):
            bn = lut_bin(frame, lut, y, x0 + i)
            s = int(tab[T_SLOT, bn])
            if s >= 0:
                acc[s] += 1
            if tab[T_STREAK, bn] > 0.5:
                acc[k] += 1
            for c in range(k + 1):
                sat[j + 1, i + 1, c] = sat[j, i + 1, c] + acc[c]


@njit(cache=True, nogil=True)
def sat_window(sat, c, wx0, wy0, wx1, wy1):
    """Count of channel c over box-relative pixels [wx0, wx1) x [wy0, wy1)."""
    return sat[wy1, wx1, c] - sat[wy0, wx1, c] - sat[wy1, wx0, c] + sat[wy0, wx0, c]


@njit(cache=True, nogil=True)
def window_score(sat, tab, k, x0, y0, bw, bh, sx, sy, half):
    """(Bhattacharyya coefficient, streak fraction) of the square window about site (sx, sy).

    The site and box are in frame pixels; the window is clipped to the box (which the caller
    sized to hold every window of its sites, so clipping only happens at the frame edge).
    """
    wx0 = max(sx - half - x0, 0)
    wx1 = min(sx + half + 1 - x0, bw)
    wy0 = max(sy - half - y0, 0)
    wy1 = min(sy + half + 1 - y0, bh)
    n = (wx1 - wx0) * (wy1 - wy0)
    if n <= 0:
        return 0.0, 0.0
    inv = 1.0 / n
    bc = 0.0
    for c in range(k):
        cnt = sat_window(sat, c, wx0, wy0, wx1, wy1)
        if cnt > 0:
            bc += tab[T_SQRTP, c] * math.sqrt(cnt * inv)
    fg = sat_window(sat, k, wx0, wy0, wx1, wy1) * inv
    return min(bc, 1.0), fg


@njit(cache=True, nogil=True)
def to_mm(hm, x, y):
    """Pixel (x, y) to table mm through the 3x3 homography stored flat in hm[0:9]."""
    w = hm[6] * x + hm[7] * y + hm[8]
    return (hm[0] * x + hm[1] * y + hm[2]) / w, (hm[3] * x + hm[4] * y + hm[5]) / w


# geo block layout: [L_mm, W_mm, H px->mm (9), H mm->px (9), n_pockets, (x_mm, y_mm, r_mm) * n]
G_PX2MM = 2
G_MM2PX = 11
G_NPK = 20
G_PK = 21


def make_geo(length_mm: float, width_mm: float, h_px_to_mm: np.ndarray, pockets_mm) -> np.ndarray:
    """The geo block the kernels read (float64, layout above) from the table and its homography."""
    h = np.asarray(h_px_to_mm, dtype=np.float64).reshape(3, 3)
    pk = np.asarray(pockets_mm, dtype=np.float64).reshape(-1, 3)
    return np.ascontiguousarray(np.concatenate([[length_mm, width_mm], h.ravel(), np.linalg.inv(h).ravel(),
                                                [len(pk)], pk.ravel()]))


@njit(cache=True, nogil=True)
def to_px(hm, x, y):
    """Table mm (x, y) to pixels through the 3x3 homography stored flat in hm[0:9]."""
    return to_mm(hm, x, y)


@njit(cache=True, nogil=True)
def site_zone(geo, x, y, margin_mm):
    """Where a ball centre at pixel (x, y) would be: 0 baize, 1 a pocket mouth, -1 impossible.

    geo: the block ``make_geo`` builds. margin_mm: how far inside the cushion line a centre
    must be (a little under the radius).
    """
    mx, my = to_mm(geo[G_PX2MM:G_PX2MM + 9], x, y)
    L = geo[0]
    W = geo[1]
    if margin_mm <= mx <= L - margin_mm and margin_mm <= my <= W - margin_mm:
        return 0
    npk = int(geo[G_NPK])
    for p in range(npk):
        px = geo[G_PK + 3 * p]
        py = geo[G_PK + 1 + 3 * p]
        pr = geo[G_PK + 2 + 3 * p]
        if (mx - px) ** 2 + (my - py) ** 2 <= pr * pr:
            return 1
    return -1


@njit(cache=True, nogil=True)
def changed_fraction(frame, lut, memo, sx, sy, half):
    """Fraction of the window's pixels whose bin differs from the reset frame's (memo[..., 2])."""
    h = frame.shape[0]
    w = frame.shape[1]
    n = 0
    d = 0
    for y in range(max(sy - half, 0), min(sy + half + 1, h)):
        for x in range(max(sx - half, 0), min(sx + half + 1, w)):
            n += 1
            if lut_bin(frame, lut, y, x) != int(memo[y, x, 2]):
                d += 1
    return d / n if n > 0 else 0.0


PATH_LAMBDA = 0.25  # cost per px of stopping short of the predicted end of the path


@njit(cache=True, nogil=True)
def path_distance(x, y, ax, ay, vx, vy, seg2, seg):
    """Distance of (x, y) from the path a -> a + v, plus PATH_LAMBDA times how far short of
    its end the nearest point is: the predicted end costs nothing, stopping dead (a collision)
    costs PATH_LAMBDA |v|, a sideways deflection its distance from the path."""
    if seg2 <= 0.0:
        return math.sqrt((x - ax) ** 2 + (y - ay) ** 2)
    t = ((x - ax) * vx + (y - ay) * vy) / seg2
    t = min(max(t, 0.0), 1.0)
    dx = x - (ax + t * vx)
    dy = y - (ay + t * vy)
    return math.sqrt(dx * dx + dy * dy) + PATH_LAMBDA * (1.0 - t) * seg


@njit(cache=True, nogil=True)
def search_population(frame, lut, tab, ball, geo, ctr, sat, memo, excl):
    """Score one ball's population about a predicted centre; returns (x, y, h, total).

    ball: (22,) float64 [k, half, -, n, cx, cy, rs, sigma, alpha, vx, vy, blur_w, margin_mm,
    use_fg, ax, ay, then the three previous best sites x, y in ball[16:22]] (``molt_shipped``
    fills it): the search box is the square of half-size rs about (cx, cy); the ball was at
    (ax, ay) and its velocity is (vx, vy) px per frame gap. A tracker's window sits at its
    rounded centre, clamped into the search box.
    The population is redrawn about the three previous bests shifted by (vx, vy): the bests
    themselves first (elitism), then 50/30/20 % uniformly within rs (offsets from ``DISC``). total = alpha * h +
    (1 - alpha) * exp(-d^2 / (2 sigma^2)), d the path distance below. h is the window's
    Bhattacharyya coefficient, or blur_w * streak fraction when that is larger and use_fg.
    excl: (M, 3) float64 [x, y, min_dist] discs no site may fall in (other balls' bodies).
    The distance d in the total weight is ``path_distance`` from the path (ax, ay) -> + (vx, vy).
    The three best distinct sites are written back to ball[16:22].
    """
    k = int(ball[0])
    half = int(ball[1])
    n = int(ball[3])
    cx = ball[4]
    cy = ball[5]
    rs = ball[6]
    sigma = ball[7]
    alpha = ball[8]
    vx = ball[9]
    vy = ball[10]
    blur_w = ball[11]
    margin = ball[12]
    use_fg = ball[13] > 0.5
    h = frame.shape[0]
    w = frame.shape[1]
    sx0 = max(int(math.floor(cx - rs)), 0)
    sx1 = min(int(math.ceil(cx + rs)) + 1, w)
    sy0 = max(int(math.floor(cy - rs)), 0)
    sy1 = min(int(math.ceil(cy + rs)) + 1, h)
    if sx1 <= sx0 or sy1 <= sy0:
        return cx, cy, 0.0, 0.0
    x0 = max(sx0 - half, 0)
    x1 = min(sx1 + half, w)
    y0 = max(sy0 - half, 0)
    y1 = min(sy1 + half, h)
    build_sat(frame, lut, tab, k, x0, y0, x1, y1, sat)
    ctr[1] += 1
    stamp = float(ctr[1])
    inv2s2 = 1.0 / (2.0 * sigma * sigma)
    # the expected path: from where the ball was (ax, ay) to where its velocity takes it
    ax = ball[14]
    ay = ball[15]
    seg2 = vx * vx + vy * vy
    seg = math.sqrt(seg2)
    bx = np.empty(3)
    by = np.empty(3)
    for j in range(3):
        bx[j] = ball[16 + 2 * j] + vx
        by[j] = ball[17 + 2 * j] + vy
    top_t = np.full(3, -1.0)
    top_x = np.zeros(3, np.int64)
    top_y = np.zeros(3, np.int64)
    top_h = np.zeros(3)
    for t in range(n):
        if t < 3:
            px = bx[t]
            py = by[t]
        else:
            j = 0 if t < n * 0.5 else (1 if t < n * 0.8 else 2)
            q = rng_next(ctr) & DISC_MASK
            px = bx[j] + DISC[q, 0] * rs
            py = by[j] + DISC[q, 1] * rs
        # a tracker stays inside its search box
        ix = min(max(int(math.floor(px + 0.5)), sx0), sx1 - 1)
        iy = min(max(int(math.floor(py + 0.5)), sy0), sy1 - 1)
        if memo[iy, ix, 1] == stamp:
            # this site was scored already by an earlier tracker: same weight, and the top-3
            # either holds it or holds three better sites, so nothing can change
            continue
        else:
            hv = 0.0
            blocked = False
            for e in range(excl.shape[0]):
                if (ix - excl[e, 0]) ** 2 + (iy - excl[e, 1]) ** 2 < excl[e, 2] * excl[e, 2]:
                    blocked = True
                    break
            if not blocked:
                zone = site_zone(geo, float(ix), float(iy), margin)
                if zone >= 0:
                    bc, fg = window_score(sat, tab, k, x0, y0, x1 - x0, y1 - y0, ix, iy, half)
                    hv = bc
                    if use_fg and blur_w * fg > hv:
                        hv = blur_w * fg
                    if zone == 1:
                        # over a pocket hole: only what differs from the empty pocket counts
                        hv *= changed_fraction(frame, lut, memo, ix, iy, half)
            memo[iy, ix, 0] = hv
            memo[iy, ix, 1] = stamp
        d = path_distance(ix, iy, ax, ay, vx, vy, seg2, seg)
        tot = alpha * hv + (1.0 - alpha) * math.exp(-d * d * inv2s2)
        # top-3 distinct sites (each site reaches here once)
        if tot > top_t[2]:
            j = 2
            while j > 0 and tot > top_t[j - 1]:
                top_t[j] = top_t[j - 1]
                top_x[j] = top_x[j - 1]
                top_y[j] = top_y[j - 1]
                top_h[j] = top_h[j - 1]
                j -= 1
            top_t[j] = tot
            top_x[j] = ix
            top_y[j] = iy
            top_h[j] = hv
    for j in range(3):
        jj = j if top_t[j] >= 0.0 else 0
        ball[16 + 2 * j] = float(top_x[jj])
        ball[17 + 2 * j] = float(top_y[jj])
    return float(top_x[0]), float(top_y[0]), top_h[0], top_t[0]


@njit(cache=True, nogil=True)
def refine_centre(frame, lut, weights, geo, cx, cy, radius, svx, svy, others, iters):
    """Sub-pixel centre: weighted centroid of the ball's colour likelihood about (cx, cy).

    weights: (N_BINS,) float64 per-bin weight. The region is the capsule of radius + 1.5 px about
    the segment (cx, cy) -/+ (svx, svy) / 2 (the streak over the exposure; zero for a sharp
    ball), so the centroid of a uniformly blurred ball is its exposure mid-point. Pixels nearer to
    a centre in others (M, 2) than to this ball's are left out, and so are pixels outside the
    baize and its pocket mouths (geo as in ``site_zone``) when the ball is near a cushion.
    The centre moves at most radius + 1 px (plus half the streak) from (cx, cy); the pixels'
    weights are read once over that reach. Returns (x, y, mass) with mass the summed weight of the last iteration (0 when
    nothing matched; x, y are then cx, cy).
    """
    h = frame.shape[0]
    w = frame.shape[1]
    rr = radius + 1.5
    hx = 0.5 * svx
    hy = 0.5 * svy
    seg2 = hx * hx + hy * hy
    ext = rr + math.sqrt(seg2)
    move = radius + 1.0 + math.sqrt(seg2)  # how far the centre may go: along a streak, its half-length more
    reach = ext + move
    bx0 = max(int(math.floor(cx - reach)), 0)
    bx1 = min(int(math.ceil(cx + reach)) + 1, w)
    by0 = max(int(math.floor(cy - reach)), 0)
    by1 = min(int(math.ceil(cy + reach)) + 1, h)
    if bx1 <= bx0 or by1 <= by0:
        return cx, cy, 0.0
    near_edge = site_zone(geo, cx - reach, cy - reach, 0.0) != 0 or site_zone(geo, cx + reach, cy + reach, 0.0) != 0 \
        or site_zone(geo, cx - reach, cy + reach, 0.0) != 0 or site_zone(geo, cx + reach, cy - reach, 0.0) != 0
    wb = np.empty((by1 - by0, bx1 - bx0))
    for py in range(by0, by1):
        for px in range(bx0, bx1):
            wgt = weights[lut_bin(frame, lut, py, px)]
            if wgt > 0.0 and near_edge and site_zone(geo, float(px), float(py), 0.0) < 0:
                wgt = 0.0
            wb[py - by0, px - bx0] = wgt
    x = cx
    y = cy
    mass = 0.0
    rr2 = rr * rr
    for _ in range(iters):
        x0 = max(int(math.floor(x - ext)), bx0)
        x1 = min(int(math.ceil(x + ext)) + 1, bx1)
        y0 = max(int(math.floor(y - ext)), by0)
        y1 = min(int(math.ceil(y + ext)) + 1, by1)
        sw = 0.0
        swx = 0.0
        swy = 0.0
        for py in range(y0, y1):
            uy = py - y
            for px in range(x0, x1):
                wgt = wb[py - by0, px - bx0]
                if wgt <= 0.0:
                    continue
                ux = px - x
                if seg2 > 0.0:
                    tt = (ux * hx + uy * hy) / seg2
                    tt = min(max(tt, -1.0), 1.0)
                    ex = ux - tt * hx
                    ey = uy - tt * hy
                else:
                    ex = ux
                    ey = uy
                d_self = ex * ex + ey * ey
                if d_self > rr2:
                    continue
                skip = False
                for o in range(others.shape[0]):
                    if (px - others[o, 0]) ** 2 + (py - others[o, 1]) ** 2 < d_self:
                        skip = True
                        break
                if skip:
                    continue
                sw += wgt
                swx += wgt * px
                swy += wgt * py
        mass = sw
        if sw <= 0.0:
            return cx, cy, 0.0
        nx = swx / sw
        ny = swy / sw
        dx = nx - cx
        dy = ny - cy
        dd = math.sqrt(dx * dx + dy * dy)
        if dd > move:
            nx = cx + dx * move / dd
            ny = cy + dy * move / dd
        moved = abs(nx - x) + abs(ny - y)
        x = nx
        y = ny
        if moved < 0.01:
            break
    return x, y, mass
