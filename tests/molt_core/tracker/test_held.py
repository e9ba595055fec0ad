"""A ball gone from bare cloth is lost, not held there forever (issue #3): the table scan
against a NumPy reference, and the tracker on small rendered scenes (DiscRenderer)."""
import numpy as np

from molt_core.tracker import MoltParams
from molt_core.tracker import layout as ml
from molt_core.tracker import search as msr
from molt_core.tracker.bench import DiscRenderer, run_tracker
from molt_core.tracker.held import cloth_only, window_coefficient
from tests.helpers.disc_scenes import reset_list, scene_frames
from tests.molt_core.tracker.test_search import LUT, make_tab, random_frame, ref_bins, ref_window_score


def ref_table_scan(bins, tab, k, half, x0, y0, x1, y1, step, excl, blur_w=0.0):
    """Direct counts: the best window over a grid of step px, then about the best one; with
    blur_w > 0 a window scores the larger of its coefficient and blur_w * its streak share."""
    def score(ix, iy):
        if any((ix - ex) ** 2 + (iy - ey) ** 2 < ed * ed for ex, ey, ed in excl):
            return None
        bc, fg = ref_window_score(bins, tab, k, x0, y0, x1, y1, ix, iy, half)
        return max(bc, blur_w * fg)
    best, bx, by = -1.0, 0, 0
    for iy in range(y0 + half, y1 - half, step):
        for ix in range(x0 + half, x1 - half, step):
            s = score(ix, iy)
            if s is not None and s > best:
                best, bx, by = s, ix, iy
    if best >= 0:
        cx, cy = bx, by
        for iy in range(max(cy - step + 1, y0 + half), min(cy + step, y1 - half)):
            for ix in range(max(cx - step + 1, x0 + half), min(cx + step, x1 - half)):
                s = score(ix, iy)
                if s is not None and s > best:
                    best, bx, by = s, ix, iy
    return float(bx), float(by), best


def test_table_scan_matches_direct_counts():
    frame = random_frame(3)
    bins = ref_bins(frame)
    present = np.unique(bins)
    tab = make_tab(list(present[1:3]), np.sqrt([0.6, 0.4]), fg_bins=present[3:4])
    tab[msr.T_SQRTP, msr.B0_SLOT] = 0.2
    # a patch of the model's colours: the best window sits in it
    frame[20:29, 40:49] = frame[bins == present[1]][0]
    bins = ref_bins(frame)
    geo = msr.make_geo(64.0, 48.0, np.eye(3), np.zeros((0, 3)))   # pixels are mm: every site on the baize
    ball = np.zeros(msr.N_SV)
    ball[msr.S_K], ball[msr.S_HALF] = 2, 3
    sat = np.zeros((49, 65, msr.C_MAX), np.int32)
    memo = np.zeros((48, 64, msr.N_MEMO))
    for excl, step in [(np.zeros((0, 3)), 3), (np.array([[44.0, 24.0, 5.0]]), 2), (np.zeros((0, 3)), 1)]:
        got = msr.table_scan(frame, LUT, tab, ball, geo, sat, memo, excl, 2, 1, 62, 47, step)
        want = ref_table_scan(bins, tab, 2, 3, 2, 1, 62, 47, step, excl)
        np.testing.assert_allclose(got, want, atol=1e-12)
        if len(excl) == 0:
            assert 40 <= got[0] <= 48 and 20 <= got[1] <= 28 and got[2] > 0.5
        else:
            assert np.hypot(got[0] - 44.0, got[1] - 24.0) >= 5.0
    # a blurred ball: its streak colours count too (a patch of them outscores the model's patch)
    frame[5:14, 8:17] = frame[bins == present[3]][0]
    bins = ref_bins(frame)
    ball[msr.S_USEFG], ball[msr.S_BLURW] = 1.0, 0.9
    got = msr.table_scan(frame, LUT, tab, ball, geo, sat, memo, np.zeros((0, 3)), 2, 1, 62, 47, 2)
    want = ref_table_scan(bins, tab, 2, 3, 2, 1, 62, 47, 2, [], blur_w=0.9)
    np.testing.assert_allclose(got, want, atol=1e-12)
    assert 8 <= got[0] <= 16 and 5 <= got[1] <= 13 and abs(got[2] - 0.9) < 1e-9
    ball[msr.S_USEFG] = 0.0
    assert msr.table_scan(frame, LUT, tab, ball, geo, sat, memo, np.zeros((0, 3)), 2, 1, 62, 47, 2)[0] >= 40


def test_window_coefficient_matches_direct_counts():
    frame = random_frame(4)
    bins = ref_bins(frame)
    present = np.unique(bins)
    tab = make_tab(list(present[:3]), np.sqrt([0.5, 0.3, 0.2]))
    tab[msr.T_SQRTP, msr.B0_SLOT] = 0.25
    for x, y, half in [(10, 10, 3), (0, 0, 4), (63, 47, 2), (30, 20, 6)]:
        want = ref_window_score(bins, tab, 3, 0, 0, 64, 48, x, y, half)[0]
        assert abs(window_coefficient(frame, LUT, tab, 3, x, y, half) - want) < 1e-12


def test_white_gone_from_bare_cloth_is_found_again_across_the_table():
    ren = DiscRenderer("snooker")
    n = 20
    white = np.tile([[180.0, 240.0]], (n, 1))
    white[6:] = [520.0, 300.0]   # gone from its place, at rest far beyond any wide search of it
    tracks = {"white": ("white", white), "red_1": ("red", np.tile([[330.0, 200.0]], (n, 1))),
              "pink": ("pink", np.tile([[420.0, 330.0]], (n, 1)))}
    p = MoltParams.shipped("snooker", ren.ppm)
    assert 340.0 > 2.0 * p.cue_exploration_radius_px   # the jump: out of reach of the wide search
    tr = run_tracker(p, scene_frames(ren, tracks, n, np.random.default_rng(0)), reset_list(ren, tracks), ren.geom)
    res = tr.result()
    err = np.linalg.norm(res["white"].xy_px - white, axis=1)
    found = np.flatnonzero(~res["white"].uncertain[6:]) + 6
    # three frames of bare cloth, then the scan on an even lost count: seen again by frame 11
    assert len(found) > 0 and found[0] <= 11, res["white"].uncertain
    assert err[found[0]:].max() < 1.0
    assert np.all(res["white"].uncertain[6:found[0]])
    for bid in ("red_1", "pink"):
        assert not res[bid].uncertain.any() and np.all(res[bid].xy_px == res[bid].xy_px[0]), bid


def test_a_ball_under_an_arm_is_not_bare_cloth_and_stays_held():
    ren = DiscRenderer("snooker")
    n = 20
    red = np.tile([[330.0, 200.0]], (n, 1))
    tracks = {"white": ("white", np.tile([[180.0, 240.0]], (n, 1))), "red_1": ("red", red),
              "pink": ("pink", np.tile([[420.0, 330.0]], (n, 1)))}
    arm = (310, 180, 355, 220, (90, 120, 170))   # a skin-coloured box over the red for 12 frames
    boxes = {f: [arm] for f in range(4, 16)}
    frames = scene_frames(ren, tracks, n, np.random.default_rng(1), boxes)
    tr = run_tracker(MoltParams.shipped("snooker", ren.ppm), frames, reset_list(ren, tracks), ren.geom)
    res = tr.result()
    assert list(np.flatnonzero(res["red_1"].uncertain)) == list(range(4, 16))
    assert np.abs(res["red_1"].xy_px - red).max() < 0.3     # held where it was, then found there
    i = list(tracks).index("red_1")
    assert tr._core.ball_i[i, ml.I_LOCKED] == 1 and tr._core.ball_i[i, ml.I_BARE] == 0


def test_which_balls_can_be_told_from_bare_cloth_and_which_are_unique():
    ren = DiscRenderer("snooker")
    tracks = {"white": ("white", np.array([[180.0, 240.0]])), "red_1": ("red", np.array([[330.0, 200.0]])),
              "red_2": ("red", np.array([[360.0, 260.0]])), "pink": ("pink", np.array([[420.0, 330.0]])),
              "green": ("green", np.array([[250.0, 330.0]]))}
    frames = scene_frames(ren, tracks, 1, np.random.default_rng(2))
    tr = run_tracker(MoltParams.shipped("snooker", ren.ppm), frames, reset_list(ren, tracks), ren.geom)
    f, i = tr._core.ball_f, tr._core.ball_i
    unique = dict(zip(tracks, i[:, ml.I_UNIQUE]))
    assert unique == {"white": 1, "red_1": 0, "red_2": 0, "pink": 1, "green": 1}
    ff0 = dict(zip(tracks, f[:, ml.F_FF0]))
    for bid in ("white", "red_1", "red_2", "pink"):
        assert ff0[bid] >= ml.BARE_TESTABLE, (bid, ff0[bid])


def test_foreground_fraction_and_cloth_only_match_direct_counts():
    rng = np.random.default_rng(5)
    frame = rng.integers(0, 256, (40, 50, 3)).astype(np.uint8)
    memo = np.zeros((40, 50, msr.N_MEMO))
    bg = frame.astype(np.float64)
    bg[10:20, 10:30] += rng.choice([0.0, 40.0], (10, 20, 3))   # some pixels differ by 40 levels
    memo[:, :, msr.M_BG:msr.M_BG + 3] = bg
    sv = np.zeros(msr.N_SV)
    sv[msr.S_GAIN:msr.S_GAIN + msr.N_BANDS] = 1.0
    sv[msr.S_FGTHR] = 20.0
    fg = np.abs(frame.astype(np.float64) - bg).max(axis=2) > 20.0
    for x, y, half in [(15, 15, 3), (0, 0, 4), (49, 39, 2), (40, 30, 5), (12.6, 19.4, 3)]:
        xi, yi = int(round(x)), int(round(y))
        want = fg[max(yi - half, 0):yi + half + 1, max(xi - half, 0):xi + half + 1].mean()
        assert abs(msr.foreground_fraction(frame, memo, xi, yi, half, sv) - want) < 1e-12
        assert cloth_only(frame, memo, sv, half, x, y) == (want < ml.FOUND_FF)


def test_a_marking_on_the_cloth_is_not_taken_for_a_lost_ball():
    # halfrate snooker seed 0: the green, lost a few frames, matched the blue's spot mark 160 px
    # off. Here a disc of the green's colours is printed on the cloth (on the empty table from
    # the reset), and the green is hidden under a baize-coloured box long enough to be searched
    # for all round: it must not be reported on the marking, and is found at its place again.
    ren = DiscRenderer("snooker")
    n = 18
    green = np.tile([[250.0, 330.0]], (n, 1))
    tracks = {"white": ("white", np.tile([[180.0, 240.0]], (n, 1))), "green": ("green", green),
              "pink": ("pink", np.tile([[420.0, 330.0]], (n, 1)))}
    drawn = dict(tracks, blue=("green", np.tile([[300.0, 300.0]], (n, 1))))   # drawn, never tracked
    baize = tuple(int(v) for v in np.array(ren.m.table.baize_rgb[::-1]) * 255.0)
    boxes = {f: [(236, 316, 265, 345, baize)] for f in range(3, 11)}
    frames = scene_frames(ren, drawn, n, np.random.default_rng(3), boxes)
    rl = [r for r in reset_list(ren, drawn) if r[0] != "blue"]
    tr = run_tracker(MoltParams.shipped("snooker", ren.ppm), frames, rl, ren.geom)
    res = tr.result()["green"]
    err = np.linalg.norm(res.xy_px - green, axis=1)
    assert err.max() < 3.0, err.round(1)
    assert not res.uncertain[12:].any(), res.uncertain
