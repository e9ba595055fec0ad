"""Shipped MOLT search kernels: shared-pass window scoring and sub-pixel refinement.

Private to the tracker. The paper's populations stay the search mechanism; what changes is how a
tracker's window is scored and what happens after the best window is chosen:

- The frame is binned only where a population can reach: a summed-area table (SAT) of the
  ball's model bins is built once over the population's search box (``build_sat``), so every
  window costs four reads per model bin, whatever the number of trackers. Trackers landing on the
  same pixel share one evaluation (``memo``).
- Integer histograms count only the bins present in the ball's model (at most ``K_MAX``), plus
  one channel for a ball whose blur has washed its colour out: its streak colours (its own
  colours mixed with the cloth's), or, where a strong prior says where it went, any pixel that
  differs from the empty table (the reset frame with the balls painted out, scaled to the
  frame's light).
- ``refine_centre`` replaces the integer window centre by a sub-pixel one: the weighted centroid of
  the ball-colour likelihood over a disc (a capsule along the streak for a blurred ball), pixels
  nearer another ball excluded, so touching balls split along their tangent.

SAT layout: ``sat`` (H + 1, W + 1, C) int32 scratch, used over a box with its own origin:
``sat[j + 1, i + 1, c]`` counts channel c over box pixels [0..j] x [0..i].
"""
import math

import numpy as np
from numba import njit

from molt_core.tracker.kernels import N_BINS, disc_table, lut_bin, rng_next, rng_uniform

K_MAX = 6          # model bins counted per ball
C_MAX = K_MAX + 1  # plus the "not baize" channel

# tabs[b, row, :] rows (float64, N_BINS wide)
T_SQRTP = 0   # sqrt of the model probability of channel j (j < k), zero beyond; and at
              # B0_SLOT the coefficient of bare baize against the model (0 for a ball unlike it)
T_SLOT = 1    # bin -> model channel (0..k-1) or -1
T_LIKE = 2    # bin -> ball-colour likelihood against the baize, 0..1 (refinement weight)
T_STREAK = 3  # bin -> 1 if a motion-blurred streak of the ball (its colours mixed with the
              # baize's) lands in it and the bin is not a baize colour, else 0
T_BAIZE = 4   # bin -> 1 if it is a baize colour (a pixel in any other bin is "foreign")
N_TAB = 5

# memo[y, x, :]: the weight of the window at (x, y) and the search that scored it, then the
# empty-table background colour there (BGR, 0-255)
M_H, M_STAMP, M_BG = 0, 1, 2
N_MEMO = 5
# the search vector ball[] (``priors.fill_search`` fills it, ``search_population`` reads it): one
# ball's search this frame
S_K = 0          # how many model bins the ball's table holds (channel S_K counts the extra colours)
S_HALF = 1       # window half-size, px
S_OFF = 2        # the ball's first tracker in the population arrays
S_N = 3          # trackers
S_CX, S_CY = 4, 5    # middle of the search box, px
S_RS = 6         # half-size of the search box, px
S_SIGMA = 7      # distance weight's spread, px
S_ALPHA = 8      # the share of the histogram weight in a tracker's total weight
S_VX, S_VY = 9, 10   # velocity over the frame gap, px
S_BLURW = 11     # weight of the extra channel's share (streak colours or foreground)
S_MARGIN = 12    # how far off the baize a site may lie, mm
S_USEFG = 13     # the extra channel: 0 none, 1 the streak colours, 2 any foreground
S_AX, S_AY = 14, 15  # where the ball was, px (the path runs from here along the velocity)
S_BEST = 16      # the three best sites so far, x, y each (6 slots), carried from frame to frame
# and the frame's light
S_FGTHR = S_BEST + 6  # foreground threshold, levels
S_GATE = 23      # histogram weight below which a window earns no distance weight
S_GAIN = 24      # N_BANDS row-band gains of the frame against the background
N_BANDS = 8
S_LAMBDA = S_GAIN + N_BANDS  # cost per px of stopping short along the path (path_distance)
N_SV = S_LAMBDA + 1
B0_SLOT = N_BINS - 1

# The shipped populations draw offsets from a fixed table of points uniform in the unit disc,
# indexed by the seeded generator: one draw a tracker instead of a rejection loop.
DISC_BITS = 13
DISC_MASK = (1 << DISC_BITS) - 1
DISC = disc_table(1 << DISC_BITS)


@njit(cache=True, nogil=True)
def is_foreground(frame, memo, y, x, ball):
    """True when pixel (y, x) differs from the empty-table background (memo[..., M_BG:]) by more
    than ball[S_FGTHR] levels in some channel, the background scaled by the frame's light in
    the pixel's row band (ball[S_GAIN:]): a ball, a streak, a hand -- anything on the cloth."""
    h = frame.shape[0]
    g = ball[S_GAIN + y * N_BANDS // h]
    thr = ball[S_FGTHR]
    for c in range(3):
        if abs(frame[y, x, c] - g * memo[y, x, M_BG + c]) > thr:
            return True
    return False


@njit(cache=True, nogil=True)
def build_sat(frame, lut, tab, ball, x0, y0, x1, y1, sat, memo):
    """Fill sat over the box [x0, x1) x [y0, y1) with counts of the k = ball[S_K] model channels,
    and in channel k the ball's streak colours (ball[S_USEFG] == 1) or the foreground pixels
    (``is_foreground``, ball[S_USEFG] == 2).

    tab: (N_TAB, N_BINS) float64 tables of one ball.
    """
    k = int(ball[S_K])
    fg_mode = ball[S_USEFG] > 1.5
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
            if fg_mode:
                if is_foreground(frame, memo, y, x0 + i, ball):
                    acc[k] += 1
            elif tab[T_STREAK, bn] > 0.5:
                acc[k] += 1
            for c in range(k + 1):
                sat[j + 1, i + 1, c] = sat[j, i + 1, c] + acc[c]


@njit(cache=True, nogil=True)
def sat_window(sat, c, wx0, wy0, wx1, wy1):
    """Count of channel c over box-relative pixels [wx0, wx1) x [wy0, wy1)."""
    return sat[wy1, wx1, c] - sat[wy0, wx1, c] - sat[wy1, wx0, c] + sat[wy0, wx0, c]


@njit(cache=True, nogil=True)
def window_score(sat, tab, k, x0, y0, bw, bh, sx, sy, half):
    """(Bhattacharyya coefficient rescaled so bare baize scores 0, foreground fraction) of the
    square window about site (sx, sy).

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
    # against the coefficient a window of bare baize would get (high for a green ball on green
    # baize): bare baize scores 0, the ball itself still about 1
    b0 = tab[T_SQRTP, B0_SLOT]
    bc = (min(bc, 1.0) - b0) / (1.0 - b0)
    return min(max(bc, 0.0), 1.0), fg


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
def foreground_fraction(frame, memo, sx, sy, half, ball):
    """Fraction of the window's pixels that differ from the empty table (``is_foreground``)."""
    h = frame.shape[0]
    w = frame.shape[1]
    n = 0
    d = 0
    for y in range(max(sy - half, 0), min(sy + half + 1, h)):
        for x in range(max(sx - half, 0), min(sx + half + 1, w)):
            n += 1
            if is_foreground(frame, memo, y, x, ball):
                d += 1
    return d / n if n > 0 else 0.0


PATH_LAMBDA = 0.25  # cost per px of stopping short of a constant-velocity prediction
DENSE_RATIO = 4     # a population this many times its box's sites scores the whole box


@njit(cache=True, nogil=True)
def path_distance(x, y, ax, ay, vx, vy, seg2, seg, lam):
    """Distance of (x, y) from the path a -> a + v, plus lam times how far short of its end
    the nearest point is: the predicted end costs nothing, stopping dead (a collision) costs
    lam |v|, a sideways deflection its distance from the path. lam 0: anywhere along the path
    is as likely (a strike or hit of unknown speed)."""
    if seg2 <= 0.0:
        return math.sqrt((x - ax) ** 2 + (y - ay) ** 2)
    t = ((x - ax) * vx + (y - ay) * vy) / seg2
    t = min(max(t, 0.0), 1.0)
    dx = x - (ax + t * vx)
    dy = y - (ay + t * vy)
    return math.sqrt(dx * dx + dy * dy) + lam * (1.0 - t) * seg


@njit(cache=True, nogil=True)
def search_population(frame, lut, tab, ball, geo, ctr, sat, memo, excl):
    """Score one ball's population about a predicted centre; returns (x, y, h, total).

    ball: (N_SV,) float64, the search vector (the S_* slots: k, half, -, n, cx, cy, rs, sigma,
    alpha, vx, vy, blur_w, margin_mm, use_fg, ax, ay, the three previous best sites x, y from
    S_BEST, then the frame's light; ``priors.fill_search`` fills it): the search box is the
    square of half-size rs about (cx, cy); the ball was at (ax, ay) and its velocity is (vx, vy) px per frame gap. A tracker's window sits at its
    rounded centre, clamped into the search box. When the population is DENSE_RATIO times the
    box's sites or more (a still ball's few pixels), the sites are scored in raster order
    instead: the population would have visited every one of them.
    The population: the three previous bests shifted by (vx, vy) first (elitism); half of the
    rest on a regular grid over the search box with a random phase (so a ball-sized patch of
    the box is never missed, which uniform draws cannot promise); the other half resampled
    50/30/20 % about the three best sites found so far, within one grid step (offsets from
    ``DISC``) -- the paper's diversity-oriented resampling, run within the frame. total = alpha * h +
    (1 - alpha) * exp(-d^2 / (2 sigma^2)) (the second term only when h >= ball[S_GATE]: in a
    wide search a poor match next door must not beat a good one further off), d the path
    distance below. h is the window's
    Bhattacharyya coefficient, or blur_w * the channel-k fraction when that is larger and
    use_fg (ball[S_USEFG]: 1 streak colours, 2 foreground, 0 neither).
    excl: (M, 3) float64 [x, y, min_dist] discs no site may fall in (other balls' bodies).
    The distance d in the total weight is ``path_distance`` from the path (ax, ay) -> + (vx, vy).
    The three best distinct sites are written back to ball[S_BEST:S_BEST + 6].
    """
    k = int(ball[S_K])
    half = int(ball[S_HALF])
    n = int(ball[S_N])
    cx = ball[S_CX]
    cy = ball[S_CY]
    rs = ball[S_RS]
    sigma = ball[S_SIGMA]
    alpha = ball[S_ALPHA]
    vx = ball[S_VX]
    vy = ball[S_VY]
    blur_w = ball[S_BLURW]
    margin = ball[S_MARGIN]
    use_fg = ball[S_USEFG] > 0.5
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
    build_sat(frame, lut, tab, ball, x0, y0, x1, y1, sat, memo)
    ctr[1] += 1
    stamp = float(ctr[1])
    inv2s2 = 1.0 / (2.0 * sigma * sigma)
    gate = ball[S_GATE]  # a window matching worse than this gets no credit for being close
    lam = ball[S_LAMBDA]
    # the expected path: from where the ball was (ax, ay) to where its velocity takes it
    ax = ball[S_AX]
    ay = ball[S_AY]
    seg2 = vx * vx + vy * vy
    seg = math.sqrt(seg2)
    bx = np.empty(3)
    by = np.empty(3)
    for j in range(3):
        bx[j] = ball[S_BEST + 2 * j] + vx
        by[j] = ball[S_BEST + 1 + 2 * j] + vy
    top_t = np.full(3, -1.0)
    top_x = np.zeros(3, np.int64)
    top_y = np.zeros(3, np.int64)
    top_h = np.zeros(3)
    bw = sx1 - sx0
    n_sites = bw * (sy1 - sy0)
    dense = n >= DENSE_RATIO * n_sites
    # a population many times larger than its box lands on every site of it: score the box
    # in raster order instead of drawing the trackers (same sites, same weights)
    n_visit = n_sites if dense else n
    # otherwise: the three carried bests; a first half on a grid over the box (random phase),
    # so no ball-sized patch of it goes unvisited; then the rest resampled 50/30/20 about the
    # three best so far within one grid step (the paper's resampling, within the frame)
    bh = sy1 - sy0
    n1 = (n - 3) // 2
    g = max(int(math.ceil(math.sqrt(max(n1, 1)))), 1)
    stx = bw / g
    sty = bh / g
    phx = 0.0
    phy = 0.0
    if not dense:
        phx = rng_uniform(ctr) * stx
        phy = rng_uniform(ctr) * sty
    rr2 = max(stx, sty)
    n2 = n - 3 - n1
    for t in range(n_visit):
        if dense:
            ix = sx0 + t % bw
            iy = sy0 + t // bw
        else:
            if t < 3:
                px = bx[t]
                py = by[t]
            elif t < 3 + n1:
                u = t - 3
                px = sx0 - 0.5 + phx + (u % g) * stx
                py = sy0 - 0.5 + phy + (u // g) * sty
            else:
                u = t - 3 - n1
                j = 0 if u < n2 * 0.5 else (1 if u < n2 * 0.8 else 2)
                if top_t[j] < 0.0:
                    j = 0
                q = rng_next(ctr) & DISC_MASK
                px = top_x[j] + DISC[q, 0] * rr2
                py = top_y[j] + DISC[q, 1] * rr2
            # a tracker stays inside its search box
            ix = min(max(int(math.floor(px + 0.5)), sx0), sx1 - 1)
            iy = min(max(int(math.floor(py + 0.5)), sy0), sy1 - 1)
            if memo[iy, ix, M_STAMP] == stamp:
                # this site was scored already by an earlier tracker: same weight, and the
                # top-3 either holds it or holds three better sites, so nothing can change
                continue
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
                    hv *= foreground_fraction(frame, memo, ix, iy, half, ball)
        memo[iy, ix, M_H] = hv
        memo[iy, ix, M_STAMP] = stamp
        d = path_distance(ix, iy, ax, ay, vx, vy, seg2, seg, lam)
        tot = alpha * hv
        if hv >= gate:
            tot += (1.0 - alpha) * math.exp(-d * d * inv2s2)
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
        ball[S_BEST + 2 * j] = float(top_x[jj])
        ball[S_BEST + 1 + 2 * j] = float(top_y[jj])
    return float(top_x[0]), float(top_y[0]), top_h[0], top_t[0]


@njit(cache=True, nogil=True)
def table_scan(frame, lut, tab, ball, geo, sat, memo, excl, x0, y0, x1, y1, step):
    """The best window of one ball's colours over the box [x0, x1) x [y0, y1) (clipped to the
    frame): the rescaled Bhattacharyya coefficient (``window_score``) at sites on a grid of
    ``step`` px from (x0 + half, y0 + half), then at every site within a step of the best one.
    A site off the baize (``site_zone`` < 0, margin ball[S_MARGIN]) or in an excl disc [x, y, d] is
    not scored; one over a pocket hole counts only what differs from the empty pocket, as in
    ``search_population``. Returns (x, y, h), h = -1.0 when no site could be scored.

    ball: a search vector (k ball[S_K], half ball[S_HALF], blur weight ball[S_BLURW], margin ball[S_MARGIN]); with
    ball[S_USEFG] == 1 a window scores the larger of that and ball[S_BLURW] * its share of streak colours.
    For a ball lost a while whose place is bare cloth: a unique ball is on the table somewhere.
    """
    k = int(ball[S_K])
    half = int(ball[S_HALF])
    margin = ball[S_MARGIN]
    x0 = max(x0, 0)
    y0 = max(y0, 0)
    x1 = min(x1, frame.shape[1])
    y1 = min(y1, frame.shape[0])
    if x1 - x0 <= 2 * half or y1 - y0 <= 2 * half:
        return 0.0, 0.0, -1.0
    build_sat(frame, lut, tab, ball, x0, y0, x1, y1, sat, memo)
    best = -1.0
    bx = 0
    by = 0
    for sweep in range(2):
        if sweep == 0:
            ya, yb, xa, xb, st = y0 + half, y1 - half, x0 + half, x1 - half, step
        else:
            if best < 0.0:
                break
            ya = max(by - step + 1, y0 + half)
            yb = min(by + step, y1 - half)
            xa = max(bx - step + 1, x0 + half)
            xb = min(bx + step, x1 - half)
            st = 1
        for iy in range(ya, yb, st):
            for ix in range(xa, xb, st):
                blocked = False
                for e in range(excl.shape[0]):
                    if (ix - excl[e, 0]) ** 2 + (iy - excl[e, 1]) ** 2 < excl[e, 2] * excl[e, 2]:
                        blocked = True
                        break
                if blocked:
                    continue
                zone = site_zone(geo, float(ix), float(iy), margin)
                if zone < 0:
                    continue
                hv, fg = window_score(sat, tab, k, x0, y0, x1 - x0, y1 - y0, ix, iy, half)
                if ball[S_USEFG] > 0.5 and ball[S_BLURW] * fg > hv:
                    hv = ball[S_BLURW] * fg   # a blurred ball: its streak colours (ball[S_BLURW] their weight)
                if zone == 1:
                    hv *= foreground_fraction(frame, memo, ix, iy, half, ball)
                if hv > best:
                    best = hv
                    bx = ix
                    by = iy
    return float(bx), float(by), best
