"""The table state carried over between shots, checked against a detection (molt_core.carry)."""
import numpy as np
import pytest

from molt_core.carry import bare_cloth_share, carry_over, drop_vanished
from molt_core.table import modality_preset

SNOOKER = modality_preset("snooker")
R = 7.0


def _b(bid, colour, x, y, r=R):
    return (bid, colour, float(x), float(y), float(r))


def test_nearby_detections_correct_the_centres_and_keep_the_ids():
    carried = [_b("white", "white", 100, 100), _b("red_1", "red", 200, 100), _b("red_2", "red", 230, 100)]
    # the detector names the reds in reading order: its red_1 is the carried red_2
    detected = [_b("white", "white", 101.5, 99.0), _b("red_1", "red", 229.0, 101.0), _b("red_2", "red", 300, 300)]
    out = {b[0]: b for b in carry_over(carried, detected, SNOOKER)}
    assert out["white"][2:4] == (101.5, 99.0)
    assert out["red_2"][2:4] == (229.0, 101.0)          # identity from the tracker, centre from the picture
    assert out["red_1"][2:4] == (200.0, 100.0)          # not seen (under an arm): where the tracker left it
    # the far red is a ball the carried state lacked: a free red id
    assert [b for b in out.values() if b[2:4] == (300.0, 300.0)][0][0] not in ("red_1", "red_2")
    assert len(out) == 4


def test_a_ball_moved_by_hand_keeps_its_identity():
    carried = [_b("white", "white", 100, 100), _b("pink", "pink", 400, 200)]
    detected = [_b("white", "white", 150, 240), _b("pink", "pink", 400.5, 200)]   # ball in hand
    out = {b[0]: b for b in carry_over(carried, detected, SNOOKER)}
    assert out["white"][2:4] == (150.0, 240.0) and out["pink"][2:4] == (400.5, 200.0)


def test_a_respotted_colour_comes_back_and_extra_balls_of_a_full_colour_are_dropped():
    reds = [_b(f"red_{k}", "red", 50 + 20 * k, 300) for k in range(1, 16)]
    carried = [_b("white", "white", 100, 100)] + reds
    detected = [_b("black", "black", 500, 200), _b("red_9", "red", 600, 50)]       # 16th red: impossible
    out = carry_over(carried, detected, SNOOKER)
    ids = [b[0] for b in out]
    assert "black" in ids and len(ids) == 17
    assert ids == [b.id for b in SNOOKER.balls if b.id in ids]                      # the set's order
    assert all(b[2:4] != (600.0, 50.0) for b in out)


def test_nothing_detected_leaves_the_carried_state():
    carried = (_b("red_1", "red", 200, 100), _b("white", "white", 100, 100))   # the set's order
    assert carry_over(carried, [], SNOOKER) == carried


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="unique"):
        carry_over([_b("white", "white", 1, 1), _b("white", "white", 5, 5)], [], SNOOKER)
    with pytest.raises(ValueError, match="near_radii"):
        carry_over([], [], SNOOKER, near_radii=0)


def _cloth_with_ball(at=(60, 40), r=7.0):
    import cv2
    img = np.full((80, 120, 3), (40, 120, 30), np.uint8)
    rng = np.random.default_rng(0)
    img = np.clip(img + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8)
    if at is not None:
        cv2.circle(img, at, int(r), (30, 30, 200), -1)
    return img


def test_bare_cloth_share_tells_a_ball_from_its_empty_place():
    img = _cloth_with_ball()
    assert bare_cloth_share(img, 60, 40, R) < 0.05        # the ball
    assert bare_cloth_share(img, 30, 40, R) > 0.95        # cloth
    assert np.isnan(bare_cloth_share(img, 3, 40, R))       # the ring leaves the frame
    # the NumPy reference: the disc against the ring's median, every channel within 30
    yy, xx = np.mgrid[0:80, 0:120]
    d2 = (xx - 62.5) ** 2 + (yy - 40) ** 2
    cloth = np.median(img[(d2 >= (1.6 * R) ** 2) & (d2 <= (2.4 * R) ** 2)].astype(np.float32), axis=0)
    inner = img[d2 <= (0.7 * R) ** 2].astype(np.float32)
    want = float((np.abs(inner - cloth).max(axis=1) <= 30).mean())
    assert bare_cloth_share(img, 62.5, 40, R) == pytest.approx(want)
    with pytest.raises(ValueError, match="radius_px"):
        bare_cloth_share(img, 60, 40, 0.2)


def test_a_carried_ball_on_bare_cloth_is_dropped_and_one_under_an_arm_kept():
    img = _cloth_with_ball()
    img[10:30, 0:50] = (90, 110, 150)                      # an arm over the cushion end
    balls = [_b("red_1", "red", 60, 40), _b("red_2", "red", 90, 40), _b("white", "white", 20, 20)]
    assert [b[0] for b in drop_vanished(balls, img, (40, 120, 30))] == ["red_1", "white"]
    assert np.isnan(bare_cloth_share(img, 20, 20, R, cloth=(40, 120, 30)))
    assert bare_cloth_share(img, 20, 20, R) > 0.9          # without the cloth's colour, the arm looks like it


def test_without_moves_a_far_lone_ball_is_not_taken_for_the_carried_one():
    carried = [_b("white", "white", 100, 100)]
    detected = [_b("white", "white", 300, 200)]   # a hand or a cue ferrule, with a player at the table
    assert carry_over(carried, detected, SNOOKER, moves=False) == tuple(carried)
    assert carry_over(carried, detected, SNOOKER)[0][2:4] == (300.0, 200.0)
