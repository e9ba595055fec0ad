"""Shipped MOLT pixel measures: sub-pixel centres, the middle of a streak, where the cue is.

Private to the tracker (shipped.py). Each reads the frame about one ball and returns a
centre or a direction; none keeps state.
"""
import math

from numba import njit

from molt_core.tracker.kernels import lut_bin
from molt_core.tracker.search import is_foreground, site_zone


@njit(cache=True, nogil=True)
def refine_centre(frame, lut, weights, geo, cx, cy, radius, svx, svy, others, iters):
    """Sub-pixel centre: weighted centroid of the ball's colour likelihood about (cx, cy).

    weights: (N_BINS,) float64 per-bin weight. The region is the capsule of radius + 1.5 px about
    the segment (cx, cy) -/+ (svx, svy) / 2 (the streak over the exposure; zero for a sharp
    ball), so the centroid of a uniformly blurred ball is its exposure mid-point. Pixels nearer to
    a centre in others (M, 2) than to this ball's are left out, and so are pixels outside the
    baize and its pocket mouths (geo as in ``site_zone``) when the ball is near a cushion.
    The centre moves at most radius + 1 px (plus half the streak) from (cx, cy). Returns
    (x, y, mass) with mass the summed weight of the last iteration (0 when nothing matched;
    x, y are then cx, cy).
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
                wgt = weights[lut_bin(frame, lut, py, px)]
                if wgt <= 0.0:
                    continue
                if near_edge and site_zone(geo, float(px), float(py), 0.0) < 0:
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


@njit(cache=True, nogil=True)
def fg_centroid(frame, memo, ball, cx, cy, svx, svy, radius, others):
    """Centroid (x, y, count) of the foreground pixels within radius + 1.5 of the segment
    (cx, cy) -/+ (svx, svy) / 2, pixels nearer a centre in others (M, 2) left out: the middle
    of a streak along a known path. count 0: nothing there (x, y are then cx, cy)."""
    h = frame.shape[0]
    w = frame.shape[1]
    rr = radius + 1.5
    hx = 0.5 * svx
    hy = 0.5 * svy
    seg2 = hx * hx + hy * hy
    ext = rr + math.sqrt(seg2)
    sw = 0.0
    sx = 0.0
    sy = 0.0
    for py in range(max(int(math.floor(cy - ext)), 0), min(int(math.ceil(cy + ext)) + 1, h)):
        for px in range(max(int(math.floor(cx - ext)), 0), min(int(math.ceil(cx + ext)) + 1, w)):
            ux = px - cx
            uy = py - cy
            tt = 0.0
            if seg2 > 0.0:
                tt = min(max((ux * hx + uy * hy) / seg2, -1.0), 1.0)
            ex = ux - tt * hx
            ey = uy - tt * hy
            d_self = ex * ex + ey * ey
            if d_self > rr * rr or not is_foreground(frame, memo, py, px, ball):
                continue
            skip = False
            for o in range(others.shape[0]):
                if (px - others[o, 0]) ** 2 + (py - others[o, 1]) ** 2 < d_self:
                    skip = True
                    break
            if skip:
                continue
            sw += 1.0
            sx += px
            sy += py
    if sw <= 0.0:
        return cx, cy, 0.0
    return sx / sw, sy / sw, sw


@njit(cache=True, nogil=True)
def foreign_centroid(frame, lut, baize_row, cx, cy, r_in, r_out, others, r_other):
    """Where the foreign things (cue, hand, arm: pixels not of a baize colour) are about a ball:
    (sum dx, sum dy, count) over every other pixel (rows and columns) between r_in and r_out of
    (cx, cy), leaving out the discs of radius r_other about the centres in others (M, 2) (the
    other balls)."""
    h = frame.shape[0]
    w = frame.shape[1]
    sx = 0.0
    sy = 0.0
    cnt = 0.0
    ri2 = r_in * r_in
    ro2 = r_out * r_out
    ro = r_other * r_other
    for y in range(max(int(cy - r_out), 0), min(int(cy + r_out) + 2, h), 2):
        for x in range(max(int(cx - r_out), 0), min(int(cx + r_out) + 2, w), 2):
            d2 = (x - cx) ** 2 + (y - cy) ** 2
            if d2 < ri2 or d2 > ro2:
                continue
            if baize_row[lut_bin(frame, lut, y, x)] > 0.5:
                continue
            near = False
            for o in range(others.shape[0]):
                if (x - others[o, 0]) ** 2 + (y - others[o, 1]) ** 2 < ro:
                    near = True
                    break
            if near:
                continue
            sx += x - cx
            sy += y - cy
            cnt += 1.0
    return sx, sy, cnt
