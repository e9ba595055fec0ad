import itertools

import numpy as np
import pytest

from molt_core.metrics import evaluate_tracks, linear_assignment, rasterise_path
from molt_core.shot import BallTrack, ShotTrack

R = 5.0


def _ball(bid, xy, frames=None, potted=None, colour="red", radius=R):
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    n = len(xy)
    frames = np.arange(n) if frames is None else np.asarray(frames)
    potted = np.zeros(n, bool) if potted is None else np.asarray(potted, bool)
    return BallTrack(bid, colour, radius, frames, xy, xy / 2.0, np.zeros(n), potted)


def _shot(balls, size=(100, 80)):
    corners = np.array([[0, 0], [99, 0], [99, 79], [0, 79]], float)
    return ShotTrack("carom", 20.0, size, max(len(b.frames) for b in balls), corners, (1854.0, 935.0), balls)


def _line(x0, y0, dx, dy, n):
    return np.column_stack([x0 + dx * np.arange(n), y0 + dy * np.arange(n)]).astype(np.float64)


# --- Hungarian against brute force -------------------------------------------------------------

def _brute(cost):
    n, m = cost.shape
    best = None
    if n <= m:
        for perm in itertools.permutations(range(m), n):
            s = sum(cost[i, perm[i]] for i in range(n))
            best = s if best is None or s < best else best
    else:
        return _brute(cost.T)
    return best


@pytest.mark.parametrize("shape", [(1, 1), (3, 3), (4, 6), (6, 4), (5, 5), (2, 7)])
def test_linear_assignment_matches_brute_force(shape):
    rng = np.random.default_rng(sum(shape))
    for _ in range(20):
        cost = rng.integers(0, 20, size=shape).astype(float)
        rows, cols = linear_assignment(cost)
        assert len(rows) == min(shape)
        assert len(set(rows.tolist())) == len(rows) and len(set(cols.tolist())) == len(cols)
        assert cost[rows, cols].sum() == pytest.approx(_brute(cost))


def test_linear_assignment_rejects_bad_input():
    with pytest.raises(ValueError, match="finite"):
        linear_assignment(np.array([[1.0, np.inf]]))
    with pytest.raises(ValueError, match="2-D"):
        linear_assignment(np.zeros(3))
    rows, cols = linear_assignment(np.zeros((0, 3)))
    assert len(rows) == 0 and len(cols) == 0


# --- rasterisation against a direct per-pixel reference ----------------------------------------

def test_rasterise_path_matches_pixel_reference():
    pts = np.array([[10.3, 12.7], [14.9, 13.1], [30.0, 40.0], [np.nan, np.nan], [98.5, 2.0]])
    mask = rasterise_path(pts, 4.5, (100, 60))
    yy, xx = np.mgrid[0:60, 0:100]
    ref = np.zeros((60, 100), bool)
    for x, y in pts[:4][np.all(np.isfinite(pts[:4]), axis=1)].tolist() + [[98.5, 2.0]]:
        ref |= (xx - x) ** 2 + (yy - y) ** 2 <= 4.5 ** 2
    assert mask.shape == (60, 100)
    assert np.array_equal(mask, ref)


# --- metrics on hand-made tracks ---------------------------------------------------------------

def test_perfect_prediction():
    gt = _shot([_ball("white", _line(10, 10, 2, 1, 20), colour="white"), _ball("red_1", _line(60, 40, 0, 0, 20))])
    m = evaluate_tracks(gt, gt)
    assert m["idf1"] == 1.0 and m["mota"] == 1.0 and m["motp_px"] == 0.0
    assert m["jaccard"] == 1.0 and m["n_moving"] == 1          # the red ball does not move
    assert m["id_switches"] == 0 and m["fp"] == 0 and m["fn"] == 0
    assert m["per_ball"]["red_1"]["moving"] is False and m["per_ball"]["red_1"]["jaccard"] is None


def test_constant_offset_gives_motp_and_partial_jaccard():
    truth = _line(10, 10, 3, 0, 20)
    gt = _shot([_ball("white", truth, colour="white")])
    pred = _shot([_ball("white", truth + [0.0, 2.0], colour="white")])
    m = evaluate_tracks(gt, pred)
    assert m["motp_px"] == pytest.approx(2.0)
    assert m["mota"] == 1.0 and m["idf1"] == 1.0
    ref_t = rasterise_path(truth, R, (100, 80))
    ref_p = rasterise_path(truth + [0.0, 2.0], R, (100, 80))
    assert m["jaccard"] == pytest.approx((ref_t & ref_p).sum() / (ref_t | ref_p).sum())
    assert 0.5 < m["jaccard"] < 1.0
    assert m["per_ball"]["white"]["mean_px"] == pytest.approx(2.0)
    assert m["per_ball"]["white"]["max_px"] == pytest.approx(2.0)


def test_names_do_not_matter_identity_is_matched():
    a, b = _line(10, 10, 2, 0, 10), _line(10, 60, 2, 0, 10)
    gt = _shot([_ball("red_1", a), _ball("red_2", b)])
    pred = _shot([_ball("red_1", b), _ball("red_2", a)])     # same balls, numbered the other way
    m = evaluate_tracks(gt, pred)
    assert m["idf1"] == 1.0 and m["mota"] == 1.0
    assert m["identity"] == {"red_1": "red_2", "red_2": "red_1"}


def test_identity_swap_counts_a_switch_and_lowers_idf1():
    # Two balls 40 px apart; halfway through the prediction swaps their labels.
    a, b = _line(10, 10, 2, 0, 20), _line(10, 50, 2, 0, 20)
    pa = np.vstack([a[:10], b[10:]])
    pb = np.vstack([b[:10], a[10:]])
    gt = _shot([_ball("red_1", a), _ball("red_2", b)])
    pred = _shot([_ball("p", pa), _ball("q", pb)])
    m = evaluate_tracks(gt, pred)
    assert m["id_switches"] == 2                      # each true ball changes hypothesis once
    assert m["fn"] == 0 and m["fp"] == 0
    assert m["mota"] == pytest.approx(1.0 - 2 / 40)
    assert m["idf1"] == pytest.approx(2 * 20 / 80)    # best global identity covers half of each
    assert m["motp_px"] == 0.0


def test_misses_false_positives_and_threshold():
    truth = _line(10, 10, 1, 0, 10)
    gt = _shot([_ball("white", truth, colour="white")])
    far = truth.copy()
    far[3:5] += [0.0, 20.0]                            # two frames far off: FN + FP each
    pred = _shot([_ball("white", far, colour="white")])
    m = evaluate_tracks(gt, pred)
    assert (m["fn"], m["fp"], m["id_switches"]) == (2, 2, 0)
    assert m["mota"] == pytest.approx(1.0 - 4 / 10)
    assert m["idf1"] == pytest.approx(2 * 8 / 20)
    # With a 25 px threshold the far frames match again.
    m2 = evaluate_tracks(gt, pred, match_px=25.0)
    assert m2["fn"] == 0 and m2["fp"] == 0 and m2["motp_px"] == pytest.approx(40.0 / 10)
    with pytest.raises(ValueError, match="match_px"):
        evaluate_tracks(gt, pred, match_px=0.0)


def test_missing_prediction_frames_are_misses_and_extra_balls_false_positives():
    truth = _line(10, 10, 1, 0, 10)
    gt = _shot([_ball("white", truth, colour="white")])
    pred = _shot([_ball("white", truth[:6], frames=np.arange(6), colour="white"),
                  _ball("ghost", _line(80, 70, 0, 0, 10))])
    m = evaluate_tracks(gt, pred)
    assert m["fn"] == 4 and m["fp"] == 10
    assert m["targets"] == 10 and m["hypotheses"] == 16
    assert m["mota"] == pytest.approx(1.0 - 14 / 10)
    assert m["identity"]["white"] == "white"


def test_potted_frames_are_not_targets():
    truth = _line(10, 10, 4, 0, 10)
    potted = np.arange(10) >= 7
    gt = _shot([_ball("red_1", truth, potted=potted)])
    # A prediction that stops at the pocket (reports potted) is perfect ...
    m = evaluate_tracks(gt, _shot([_ball("red_1", truth, potted=potted)]))
    assert m["targets"] == 7 and m["mota"] == 1.0 and m["jaccard"] == 1.0
    # ... one that keeps reporting the ball on the table has 3 false positives.
    m2 = evaluate_tracks(gt, _shot([_ball("red_1", truth)]))
    assert m2["fp"] == 3 and m2["fn"] == 0
    assert m2["per_ball"]["red_1"]["moving"] is True


def test_frame_size_mismatch_is_an_error():
    gt = _shot([_ball("white", _line(10, 10, 1, 0, 5))])
    pred = _shot([_ball("white", _line(10, 10, 1, 0, 5))], size=(200, 80))
    with pytest.raises(ValueError, match="frame sizes differ"):
        evaluate_tracks(gt, pred)
