"""Shipped MOLT search kernels (SAT scoring, population search, sub-pixel refinement) against
slow NumPy references that count pixels directly."""
import numpy as np
import pytest

from molt_core.geometry import nominal_geometry
from molt_core.tracker import kernels as mk
from molt_core.tracker import refine as mrf
from molt_core.tracker import search as msr
from tests.molt_core.tracker.test_kernels import ref_disc, ref_rng

LUT = mk.bgr_bin_lut()


def ref_bins(frame):
    idx = ((frame[..., 0].astype(np.int64) >> 3) << 10) | ((frame[..., 1].astype(np.int64) >> 3) << 5) | (frame[..., 2].astype(np.int64) >> 3)
    return LUT[idx]


def make_tab(model_bins, sqrtp, fg_bins=(), like=None):
    tab = np.zeros((msr.N_TAB, mk.N_BINS))
    tab[msr.T_SLOT, :] = -1
    for j, b in enumerate(model_bins):
        tab[msr.T_SLOT, b] = j
        tab[msr.T_SQRTP, j] = sqrtp[j]
    for b in fg_bins:
        tab[msr.T_STREAK, b] = 1.0
    if like is not None:
        tab[msr.T_LIKE] = like
    return tab


def random_frame(seed, h=48, w=64):
    rng = np.random.default_rng(seed)
    palette = np.array([[40, 120, 30], [30, 30, 200], [220, 220, 220], [20, 160, 200], [10, 10, 10]], np.uint8)
    return np.ascontiguousarray(palette[rng.integers(0, len(palette), (h, w))])


def ref_window_score(bins, tab, k, x0, y0, x1, y1, sx, sy, half):
    wx0, wx1 = max(sx - half, x0), min(sx + half + 1, x1)
    wy0, wy1 = max(sy - half, y0), min(sy + half + 1, y1)
    win = bins[wy0:wy1, wx0:wx1]
    if win.size == 0:
        return 0.0, 0.0
    slots = tab[msr.T_SLOT][win]
    bc = sum(tab[msr.T_SQRTP, j] * np.sqrt(np.sum(slots == j) / win.size) for j in range(k))
    b0 = tab[msr.T_SQRTP, msr.B0_SLOT]
    bc = np.clip((min(bc, 1.0) - b0) / (1.0 - b0), 0.0, 1.0)
    return bc, float(np.mean(tab[msr.T_STREAK][win] > 0.5))


def test_sat_window_scores_match_direct_counts():
    frame = random_frame(0)
    bins = ref_bins(frame)
    present = np.unique(bins)
    model = list(present[:3])
    tab = make_tab(model, np.sqrt([0.5, 0.3, 0.2]), fg_bins=present[1:])
    tab[msr.T_SQRTP, msr.B0_SLOT] = 0.3   # a ball a little like the baize
    k = 3
    sat = np.zeros((49, 65, msr.C_MAX), np.int32)
    x0, y0, x1, y1 = 5, 4, 50, 40
    ball = np.zeros(msr.N_SV)
    ball[msr.S_K] = k
    ball[msr.S_USEFG] = 1.0   # channel k counts the streak colours
    msr.build_sat(frame, LUT, tab, ball, x0, y0, x1, y1, sat, np.zeros((48, 64, msr.N_MEMO)))
    for sx, sy, half in [(10, 10, 3), (27, 20, 5), (6, 5, 2), (48, 38, 4), (30, 30, 0)]:
        got = msr.window_score(sat, tab, k, x0, y0, x1 - x0, y1 - y0, sx, sy, half)
        want = ref_window_score(bins, tab, k, x0, y0, x1, y1, sx, sy, half)
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_disc_table_is_uniform_in_the_unit_disc():
    d = np.hypot(msr.DISC[:, 0], msr.DISC[:, 1])
    assert msr.DISC.shape == (1 << msr.DISC_BITS, 2) and d.max() <= 1.0
    assert abs(np.mean(d < 0.5) - 0.25) < 0.02 and abs(np.mean(msr.DISC[:, 0] > 0) - 0.5) < 0.02
    state = [int(mk.rng_state(20240601)[0])]
    want = np.array([ref_disc(state, 1.0) for _ in range(5)])
    np.testing.assert_allclose(msr.DISC[:5], want, atol=1e-12)


def test_site_zone_matches_table_geometry():
    geom = nominal_geometry((640, 480), (1854.0, 935.0), 0.2833)
    pockets = np.array([[0.0, 0.0, 43.0], [1854.0, 935.0, 43.0], [927.0, 0.0, 45.0]])
    geo = msr.make_geo(1854.0, 935.0, geom.h_px_to_mm(), pockets)
    rng = np.random.default_rng(1)
    pts = rng.uniform([0, 0], [640, 480], (400, 2))
    mm = geom.px_to_mm(pts)
    for (x, y), (mx, my) in zip(pts, mm):
        want = 0 if (20 <= mx <= 1834 and 20 <= my <= 915) else (
            1 if any(np.hypot(mx - p[0], my - p[1]) <= p[2] for p in pockets) else -1)
        assert msr.site_zone(geo, x, y, 20.0) == want
        gx, gy = msr.to_mm(geo[msr.G_PX2MM:msr.G_PX2MM + 9], x, y)
        assert gx == pytest.approx(mx, abs=1e-6) and gy == pytest.approx(my, abs=1e-6)
        bx, by = msr.to_px(geo[msr.G_MM2PX:msr.G_MM2PX + 9], gx, gy)
        assert bx == pytest.approx(x, abs=1e-6) and by == pytest.approx(y, abs=1e-6)


def ref_path_distance(x, y, ax, ay, vx, vy, lam=msr.PATH_LAMBDA):
    """Distance to the nearest point a + t v (t in [0, 1]) plus lambda (1 - t) |v|, by brute force."""
    t = np.linspace(0.0, 1.0, 20001)
    d = np.hypot(x - (ax + t * vx), y - (ay + t * vy))
    k = int(np.argmin(d))
    return d[k] + lam * (1.0 - t[k]) * np.hypot(vx, vy)


def test_path_distance_matches_brute_force():
    for args in [(3.0, 4.0, 0.0, 0.0, 0.0, 0.0), (5.0, 1.0, 0.0, 0.0, 10.0, 0.0), (-2.0, 1.0, 0.0, 0.0, 10.0, 0.0),
                 (12.0, -3.0, 1.0, 1.0, 8.0, -6.0)]:
        vx, vy = args[4], args[5]
        for lam in (msr.PATH_LAMBDA, 0.0):
            got = msr.path_distance(*args, vx * vx + vy * vy, np.hypot(vx, vy), lam)
            assert got == pytest.approx(ref_path_distance(*args, lam=lam), abs=1e-3)


def ref_search(frame, tab, ball, geo, state, excl, fg_ref):
    """The population search written out: no SAT, no memo, windows counted directly."""
    k, half, off, n = (int(v) for v in ball[:4])
    cx, cy, rs, sigma, alpha, vx, vy, blur_w, margin, use_fg = ball[msr.S_CX:msr.S_USEFG + 1]
    h, w = frame.shape[:2]
    bins = ref_bins(frame)
    sx0, sx1 = max(int(np.floor(cx - rs)), 0), min(int(np.ceil(cx + rs)) + 1, w)
    sy0, sy1 = max(int(np.floor(cy - rs)), 0), min(int(np.ceil(cy + rs)) + 1, h)
    x0, x1 = max(sx0 - half, 0), min(sx1 + half, w)
    y0, y1 = max(sy0 - half, 0), min(sy1 + half, h)
    bests = [(ball[msr.S_BEST + 2 * j] + vx, ball[msr.S_BEST + 1 + 2 * j] + vy) for j in range(3)]
    scored = []
    bw, bh = sx1 - sx0, sy1 - sy0
    n_sites = bw * bh
    dense = n >= msr.DENSE_RATIO * n_sites
    n1 = (n - 3) // 2
    n2 = n - 3 - n1
    g = max(int(np.ceil(np.sqrt(max(n1, 1)))), 1)
    stx, sty = bw / g, bh / g
    if not dense:
        phx = ref_rng(state) / 4294967296.0 * stx
        phy = ref_rng(state) / 4294967296.0 * sty

    def top3():
        seen = {}
        for tot, t, ix, iy, hv in scored:
            if (ix, iy) not in seen:
                seen[(ix, iy)] = (tot, t, hv)
        return sorted(seen.items(), key=lambda kv: (-kv[1][0], kv[1][1]))[:3]

    for t in range(n_sites if dense else n):
        if dense:
            px, py = sx0 + t % bw, sy0 + t // bw
        elif t < 3:
            px, py = bests[t]
        elif t < 3 + n1:
            u = t - 3
            px, py = sx0 - 0.5 + phx + (u % g) * stx, sy0 - 0.5 + phy + (u // g) * sty
        else:
            u = t - 3 - n1
            top = top3()
            j = 0 if u < n2 * 0.5 else (1 if u < n2 * 0.8 else 2)
            j = j if j < len(top) else 0
            q = ref_rng(state) & msr.DISC_MASK
            (cx_, cy_), _ = top[j]
            px, py = cx_ + msr.DISC[q, 0] * max(stx, sty), cy_ + msr.DISC[q, 1] * max(stx, sty)
        ix = min(max(int(np.floor(px + 0.5)), sx0), sx1 - 1)
        iy = min(max(int(np.floor(py + 0.5)), sy0), sy1 - 1)
        hv = 0.0
        if not any((ix - e[0]) ** 2 + (iy - e[1]) ** 2 < e[2] ** 2 for e in excl):
            zone = msr.site_zone(geo, float(ix), float(iy), margin)
            if zone >= 0:
                bc, fg = ref_window_score(bins, tab, k, x0, y0, x1, y1, ix, iy, half)
                hv = max(bc, blur_w * fg) if use_fg > 0.5 else bc
                if zone == 1:
                    fgm = fg_ref[max(iy - half, 0):iy + half + 1, max(ix - half, 0):ix + half + 1]
                    hv *= float(np.mean(fgm))
        tot = alpha * hv
        if hv >= ball[msr.S_GATE]:
            d = ref_path_distance(ix, iy, ball[msr.S_AX], ball[msr.S_AY], vx, vy, lam=ball[msr.S_LAMBDA])
            tot += (1 - alpha) * np.exp(-d ** 2 / (2 * sigma ** 2))
        scored.append((tot, t, ix, iy, hv))
    # best distinct sites, first occurrence of a site wins ties, earlier trackers first
    seen = {}
    for tot, t, ix, iy, hv in scored:
        if (ix, iy) not in seen:
            seen[(ix, iy)] = (tot, t, hv)
    ranked = sorted(seen.items(), key=lambda kv: (-kv[1][0], kv[1][1]))
    return ranked


@pytest.mark.parametrize("use_fg,excl,n,rs,gate", [(0.0, [], 60, 6.0, 0.0), (1.0, [(30.0, 22.0, 4.0)], 60, 6.0, 0.0),
                                                   (0.0, [], 400, 3.0, 0.0), (0.0, [], 60, 9.0, 0.5)])
def test_search_population_matches_reference(use_fg, excl, n, rs, gate):
    frame = random_frame(2)
    frame[18:27, 26:35] = (30, 30, 200)  # a red "ball" about (30, 22)
    geom = nominal_geometry((64, 48), (1854.0, 935.0), 0.03)
    geo = msr.make_geo(1854.0, 935.0, geom.h_px_to_mm(), [])
    bins = ref_bins(frame)
    red_bin = int(bins[22, 30])
    tab = make_tab([red_bin, int(bins[0, 0])], [np.sqrt(0.9), np.sqrt(0.1)], fg_bins=[red_bin])
    ball = np.zeros(msr.N_SV)
    ball[:msr.S_BEST] = (2, 3, 0, n, 28.3, 21.6, rs, 3.0, 0.5, 0.4, -0.2, 0.8, 1.0, use_fg, 28.1, 21.7)  # S_K..S_AY
    ball[msr.S_BEST:msr.S_BEST + 6] = (29.0, 22.0, 27.0, 21.0, 31.0, 23.0)
    ball[msr.S_GATE] = gate
    ball[msr.S_LAMBDA] = msr.PATH_LAMBDA
    ctr = np.zeros(4, np.int64)
    ctr[0] = mk.rng_state(11)[0]
    state = [int(ctr[0])]
    sat = np.zeros((49, 65, msr.C_MAX), np.int32)
    memo = np.zeros((48, 64, msr.N_MEMO))
    ex = np.asarray(excl, dtype=np.float64).reshape(-1, 3)
    want = ref_search(frame, tab, ball.copy(), geo, state, excl, None)
    x, y, h, tot = msr.search_population(frame, LUT, tab, ball, geo, ctr, sat, memo, ex)
    (wx, wy), (wtot, _t, wh) = want[0]
    assert (x, y) == (wx, wy)
    assert h == pytest.approx(wh, abs=1e-12) and tot == pytest.approx(wtot, abs=1e-12)
    assert [tuple(ball[msr.S_BEST + 2 * j:msr.S_BEST + 2 + 2 * j]) for j in range(3)] == [site for site, _ in want[:3]]
    assert int(ctr[0]) == state[0]
    if excl:
        assert (x - 30.0) ** 2 + (y - 22.0) ** 2 >= 16.0
    else:
        assert abs(x - 30) <= 2 and abs(y - 22) <= 1


def ref_refine(frame, weights, cx, cy, radius, svx, svy, others, iters):
    bins = ref_bins(frame)
    h, w = bins.shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    x, y = cx, cy
    rr = radius + 1.5
    hx, hy = svx / 2, svy / 2
    seg2 = hx * hx + hy * hy
    mass = 0.0
    for _ in range(iters):
        ux, uy = xx - x, yy - y
        if seg2 > 0:
            t = np.clip((ux * hx + uy * hy) / seg2, -1, 1)
            ex, ey = ux - t * hx, uy - t * hy
        else:
            ex, ey = ux, uy
        d2 = ex * ex + ey * ey
        wgt = weights[bins] * (d2 <= rr * rr)
        for ox, oy in others:
            wgt = wgt * ~((xx - ox) ** 2 + (yy - oy) ** 2 < d2)
        mass = wgt.sum()
        if mass <= 0:
            return cx, cy, 0.0
        nx, ny = (wgt * xx).sum() / mass, (wgt * yy).sum() / mass
        d = np.hypot(nx - cx, ny - cy)
        move = radius + 1.0 + np.sqrt(seg2)
        if d > move:
            nx, ny = cx + (nx - cx) * move / d, cy + (ny - cy) * move / d
        moved = abs(nx - x) + abs(ny - y)
        x, y = nx, ny
        if moved < 0.01:
            break
    return x, y, mass


def _disc_frame(centres, radius, h=60, w=80, streak=(0.0, 0.0)):
    frame = np.zeros((h, w, 3), np.uint8)
    frame[:] = (40, 130, 30)
    yy, xx = np.mgrid[0:h, 0:w]
    for cx, cy in centres:
        for s in np.linspace(-0.5, 0.5, 9):
            px, py = cx + s * streak[0], cy + s * streak[1]
            frame[(xx - px) ** 2 + (yy - py) ** 2 <= radius ** 2] = (30, 30, 210)
    return frame


def test_refine_centre_matches_reference_and_finds_the_centre():
    frame = _disc_frame([(30.3, 25.6)], 6.5)
    geom = nominal_geometry((80, 60), (1854.0, 935.0), 0.04)
    geo = msr.make_geo(1854.0, 935.0, geom.h_px_to_mm(), [])
    bins = ref_bins(frame)
    weights = np.zeros(mk.N_BINS)
    weights[bins[25, 30]] = 1.0
    got = mrf.refine_centre(frame, LUT, weights, geo, 28.0, 27.0, 6.5, 0.0, 0.0, np.zeros((0, 2)), 6)
    want = ref_refine(frame, weights, 28.0, 27.0, 6.5, 0.0, 0.0, [], 6)
    np.testing.assert_allclose(got, want, atol=1e-9)
    assert abs(got[0] - 30.3) < 0.2 and abs(got[1] - 25.6) < 0.2


def test_refine_splits_touching_balls_and_follows_a_streak():
    frame = _disc_frame([(30.0, 30.0), (43.0, 30.0)], 6.5)
    geom = nominal_geometry((80, 60), (1854.0, 935.0), 0.04)
    geo = msr.make_geo(1854.0, 935.0, geom.h_px_to_mm(), [])
    bins = ref_bins(frame)
    weights = np.zeros(mk.N_BINS)
    weights[bins[30, 30]] = 1.0
    others = np.array([[43.0, 30.0]])
    got = mrf.refine_centre(frame, LUT, weights, geo, 31.5, 30.0, 6.5, 0.0, 0.0, others, 6)
    want = ref_refine(frame, weights, 31.5, 30.0, 6.5, 0.0, 0.0, others, 6)
    np.testing.assert_allclose(got, want, atol=1e-9)
    assert abs(got[0] - 30.0) < 0.3
    alone = mrf.refine_centre(frame, LUT, weights, geo, 31.5, 30.0, 6.5, 0.0, 0.0, np.zeros((0, 2)), 6)
    assert alone[0] > got[0] + 0.5  # without the neighbour's exclusion it is pulled across
    streak = _disc_frame([(40.0, 30.0)], 6.0, streak=(16.0, 0.0))
    got = mrf.refine_centre(streak, LUT, weights, geo, 37.0, 31.0, 6.0, 16.0, 0.0, np.zeros((0, 2)), 6)
    want = ref_refine(streak, weights, 37.0, 31.0, 6.0, 16.0, 0.0, [], 6)
    np.testing.assert_allclose(got, want, atol=1e-9)
    assert abs(got[0] - 40.0) < 0.3 and abs(got[1] - 30.0) < 0.3


def ref_foreground(frame, bg, gains, thr):
    h = frame.shape[0]
    g = np.asarray(gains)[(np.arange(h) * msr.N_BANDS) // h][:, None, None]
    return np.any(np.abs(frame.astype(np.float64) - g * bg) > thr, axis=2)


def test_foreground_channel_and_fg_centroid_match_reference():
    rng = np.random.default_rng(7)
    bg = np.full((48, 64, 3), (40.0, 130.0, 30.0)) + rng.normal(0, 2, (48, 64, 3))
    frame = np.clip(bg * 1.05 + rng.normal(0, 2, bg.shape), 0, 255).astype(np.uint8)
    yy, xx = np.mgrid[0:48, 0:64]
    streak = ((yy - 24) ** 2 < 30) & (xx > 20) & (xx < 40)       # a pale streak, 20 px long
    frame[streak] = (110, 170, 110)
    memo = np.zeros((48, 64, msr.N_MEMO))
    memo[:, :, msr.M_BG:msr.M_BG + 3] = bg
    ball = np.zeros(msr.N_SV)
    ball[msr.S_K] = 1
    ball[msr.S_USEFG] = 2.0                                      # channel k counts foreground
    ball[msr.S_FGTHR] = 20.0
    ball[msr.S_GAIN:msr.S_GAIN + msr.N_BANDS] = 1.05
    want = ref_foreground(frame, bg, ball[msr.S_GAIN:], 20.0)
    assert want[streak].all() and want[~streak].mean() < 0.01
    tab = make_tab([int(ref_bins(frame)[24, 30])], [1.0])
    sat = np.zeros((49, 65, msr.C_MAX), np.int32)
    msr.build_sat(frame, LUT, tab, ball, 0, 0, 64, 48, sat, memo)
    for sx, sy, half in [(30, 24, 3), (10, 10, 4), (22, 20, 5)]:
        bc, fg = msr.window_score(sat, tab, 1, 0, 0, 64, 48, sx, sy, half)
        win = want[max(sy - half, 0):sy + half + 1, max(sx - half, 0):sx + half + 1]
        assert fg == pytest.approx(win.mean(), abs=1e-12)
    cx, cy, cnt = mrf.fg_centroid(frame, memo, ball, 26.0, 24.0, 20.0, 0.0, 4.0, np.zeros((0, 2)))
    # reference: foreground pixels within 5.5 px of the segment (16, 24)-(36, 24)
    t = np.clip((xx - 26.0) / 10.0, -1, 1)
    near = (xx - 26.0 - 10.0 * t) ** 2 + (yy - 24.0) ** 2 <= 5.5 ** 2
    sel = near & want
    assert cnt == sel.sum()
    assert cx == pytest.approx(xx[sel].mean()) and cy == pytest.approx(yy[sel].mean())
    assert abs(cx - 29.5) < 1.0 and abs(cy - 24.0) < 0.5


# ---------------------------------------------------------------- contact of a hitter

def ref_incoming_hit(a, v, b, rr):
    """NumPy reference: march the hitter from a along v (one frame, 20001 steps) to the first
    point within rr of b; the hit ball goes along the line of centres there with the hitter's
    velocity component along it (equal masses). None when it never gets within rr."""
    t = np.linspace(0.0, 1.0, 20001)
    path = a[None, :] + t[:, None] * v[None, :]
    inside = np.flatnonzero(np.linalg.norm(path - b, axis=1) <= rr)
    if len(inside) == 0 or inside[0] == 0:
        return None
    n = b - path[inside[0]]
    n /= np.linalg.norm(n)
    return n * max(float(v @ n), 0.0)


@pytest.mark.parametrize("end", [(474.2, 175.2), (480.0, 160.0), (505.0, 168.0)])
def test_a_hit_goes_along_the_line_of_centres_where_the_incoming_path_touches(end):
    """Clean blackball seed 3's hit: the white comes in at (30.3, -19.1) px/frame and stops beside
    the red; the line of centres from where it ended the frame sends the red 9 degrees off its
    true line (it was followed 10-22 px off for three frames). Wherever the hitter ends, the
    velocity is the one from the incoming path, as the NumPy reference marches it."""
    from molt_core.tracker import layout as ml
    from molt_core.tracker.priors import contact

    ball_f = np.zeros((2, ml.NF))
    ball_i = np.zeros((2, ml.NI), np.int64)
    ball_i[:, ml.I_STATE] = ml.ON_TABLE
    ball_i[1, ml.I_LOCKED] = 1
    white, red = np.array([473.3, 179.1]), np.array([488.8, 171.0])
    v = np.array([30.3, -19.1])
    for k, (xy, r) in enumerate([(white, 7.3), (red, 7.3)]):
        ball_f[k, ml.F_OX], ball_f[k, ml.F_OY], ball_f[k, ml.F_R] = xy[0], xy[1], r
    ball_f[0, ml.F_VX], ball_f[0, ml.F_VY] = v
    endx = np.array([end[0], red[0]])
    endy = np.array([end[1], red[1]])
    vel = np.zeros(2)
    assert contact(1, ball_f, ball_i, endx, endy, 3.0, 1.0, vel) == 0
    ref = ref_incoming_hit(white, v, red, 14.6)
    assert ref is not None
    np.testing.assert_allclose(vel, ref, atol=0.02)
    # the red's true line in the render: (29.2, -15.0) px/frame, 27 degrees up
    assert abs(np.degrees(np.arctan2(-vel[1], vel[0])) - 27.2) < 3.0


def test_no_incoming_touch_keeps_the_closest_approach():
    """A hitter whose incoming path never comes within two radii (a glancing pass inside the
    contact margin) keeps the closest-approach line; one already touching at its start too."""
    from molt_core.tracker import layout as ml
    from molt_core.tracker.priors import contact

    ball_f = np.zeros((2, ml.NF))
    ball_i = np.zeros((2, ml.NI), np.int64)
    ball_i[:, ml.I_STATE] = ml.ON_TABLE
    ball_i[1, ml.I_LOCKED] = 1
    ball_f[:, ml.F_R] = 7.0
    ball_f[0, ml.F_OX], ball_f[0, ml.F_OY] = 100.0, 100.0
    ball_f[1, ml.F_OX], ball_f[1, ml.F_OY] = 120.0, 116.0   # 16 px off the hitter's line
    ball_f[0, ml.F_VX] = 40.0
    vel = np.zeros(2)
    endx, endy = np.array([140.0, 120.0]), np.array([100.0, 116.0])
    assert contact(1, ball_f, ball_i, endx, endy, 3.0, 1.0, vel) == 0
    assert vel[0] == pytest.approx(0.0) and vel[1] == pytest.approx(0.0)  # closest approach straight below: no push along
