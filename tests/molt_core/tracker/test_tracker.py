"""MoltTracker and MoltParams: the API contract, checked arguments, and tracking behaviour on
small rendered scenes (molt_core.tracker.bench.DiscRenderer)."""
import numpy as np
import pytest

from molt_core.table import modality_preset
from molt_core.tracker import PAPER_PX_PER_MM, MoltParams, MoltTracker, TrackArrays
from molt_core.tracker.bench import DiscRenderer, disc_clip, run_tracker
from tests.helpers.disc_scenes import reset_list, scene_frames

SNOOKER = modality_preset("snooker")


# ---------------------------------------------------------------- params

def test_paper_defaults_follow_the_paper_and_scale_with_the_table():
    p = MoltParams.paper("snooker", PAPER_PX_PER_MM)
    assert p.trackers_for("white") == (2000, pytest.approx(100.0))
    assert p.trackers_for("red_3") == (400, pytest.approx(80.0))
    assert p.alpha == 0.5 and p.paper_faithful
    assert not any([p.hard_bodies, p.motion_prior, p.blur_model, p.subpixel, p.still_lock, p.pot_from_path, p.recovery,
                    p.circle_fit])
    big = MoltParams.paper(SNOOKER, 2 * PAPER_PX_PER_MM)
    assert big.trackers_for("white") == (2000, pytest.approx(200.0))
    assert len(big.pockets_mm) == 6 and big.table_size_mm == (1854.0, 935.0)
    s = MoltParams.shipped("carom", PAPER_PX_PER_MM)
    assert not s.paper_faithful and s.hard_bodies and s.recovery and s.pockets_mm == ()
    assert s.trackers_for("red") == (400, pytest.approx(80.0))


def test_per_ball_overrides_win():
    p = MoltParams.shipped("snooker", PAPER_PX_PER_MM, per_ball=(("pink", 50, 20.0),))
    assert p.trackers_for("pink") == (50, 20.0)
    assert p.with_changes(cue_trackers=30).trackers_for("white")[0] == 30


@pytest.mark.parametrize("changes,word", [
    ({"alpha": 1.5}, r"alpha=1.5 must be a number in \[0.0, 1.0\]"),
    ({"cue_trackers": 2}, r"cue_trackers=2 must be a number in \[3, 20000\]"),
    ({"other_trackers": 10.5}, "other_trackers=10.5 must be an integer"),
    ({"other_exploration_radius_px": 0.0}, "other_exploration_radius_px"),
    ({"exposure_fraction": -0.1}, "exposure_fraction"),
    ({"per_ball": (("white", 1, 10.0),)}, "per_ball entry"),
    ({"hard_bodies": True}, "paper_faithful=True runs the paper as written; turn off hard_bodies"),
])
def test_params_are_checked_up_front(changes, word):
    with pytest.raises(ValueError, match=word):
        MoltParams.paper("snooker", PAPER_PX_PER_MM, **changes)


def test_bad_modality_scale_and_fields_are_named():
    with pytest.raises(ValueError, match="unknown modality 'pool'"):
        MoltParams.shipped("pool", PAPER_PX_PER_MM)
    with pytest.raises(ValueError, match="px_per_mm=0.0 must be"):
        MoltParams.shipped("snooker", 0.0)
    with pytest.raises(ValueError, match="no field.*speed"):
        MoltParams.shipped("snooker", PAPER_PX_PER_MM).with_changes(speed=3)


# ---------------------------------------------------------------- API contract

def _small_scene(n_frames=6, seed=0):
    return disc_clip("carom", n_frames=n_frames, seed=seed, n_moving=1, speed_px=(4.0, 6.0))


def test_tracker_arguments_are_checked():
    clip = _small_scene(2)
    p = MoltParams.shipped("carom", clip.px_per_mm, cue_trackers=50, other_trackers=20)
    with pytest.raises(ValueError, match="params must be a MoltParams"):
        MoltTracker({"alpha": 0.5})
    with pytest.raises(ValueError, match="seed"):
        MoltTracker(p, seed=-1)
    tr = MoltTracker(p)
    with pytest.raises(RuntimeError, match="reset"):
        tr.step(clip.frames[1], 1)
    f0 = clip.frames[0]
    with pytest.raises(ValueError, match=r"\(H, W, 3\) uint8"):
        tr.reset(f0.astype(np.float32), clip.balls, clip.geom, 0)
    with pytest.raises(ValueError, match="balls is empty"):
        tr.reset(f0, [], clip.geom, 0)
    with pytest.raises(ValueError, match="'red' appears twice"):
        tr.reset(f0, clip.balls + [clip.balls[-1]], clip.geom, 0)
    with pytest.raises(ValueError, match="outside the 640x480 frame"):
        tr.reset(f0, [("white", "white", 700.0, 10.0, 8.0)], clip.geom, 0)
    with pytest.raises(ValueError, match="radius_px=0.5 must be in"):
        tr.reset(f0, [("white", "white", 70.0, 10.0, 0.5)], clip.geom, 0)
    with pytest.raises(ValueError, match="geom must be a BaizeGeometry"):
        tr.reset(f0, clip.balls, None, 0)
    with pytest.raises(ValueError, match="frame_index=-1"):
        tr.reset(f0, clip.balls, clip.geom, -1)
    with pytest.raises(ValueError, match="moving must be a mapping"):
        tr.reset(f0, clip.balls, clip.geom, 0, moving=[("white", (1.0, 2.0))])
    with pytest.raises(ValueError, match=r"moving names ball 'pink', which is not among the balls"):
        tr.reset(f0, clip.balls, clip.geom, 0, moving={"pink": (1.0, 2.0)})
    with pytest.raises(ValueError, match=r"moving\['red'\]=3.0 must be \(vx, vy\) px/frame"):
        tr.reset(f0, clip.balls, clip.geom, 0, moving={"red": 3.0})
    with pytest.raises(ValueError, match=r"moving\['red'\]=\(1.0, 2.0, 3.0\) must be"):
        tr.reset(f0, clip.balls, clip.geom, 0, moving={"red": (1.0, 2.0, 3.0)})
    with pytest.raises(ValueError, match=r"moving\['red'\]=\('a', 2.0\) must be"):
        tr.reset(f0, clip.balls, clip.geom, 0, moving={"red": ("a", 2.0)})
    with pytest.raises(ValueError, match=r"moving\['red'\]=\(nan, 0.0\) px/frame must be finite"):
        tr.reset(f0, clip.balls, clip.geom, 0, moving={"red": (float("nan"), 0.0)})
    with pytest.raises(ValueError, match=r"moving\['red'\]=\(0.0, 700.0\) px/frame must be finite and at most 640"):
        tr.reset(f0, clip.balls, clip.geom, 0, moving={"red": (0.0, 700.0)})
    tr.reset(f0, clip.balls, clip.geom, 10)
    with pytest.raises(ValueError, match="must be greater than the previous frame's"):
        tr.step(clip.frames[1], 10)
    with pytest.raises(ValueError, match="reset on 640x480"):
        tr.step(clip.frames[1][:200], 11)


@pytest.mark.parametrize("mode", ["paper", "shipped"])
def test_result_arrays_and_quality_block(mode):
    clip = _small_scene(5)
    p = getattr(MoltParams, mode)("carom", clip.px_per_mm, cue_trackers=200, other_trackers=60)
    tr = MoltTracker(p, seed=1)
    tr.reset(clip.frames[0], clip.balls, clip.geom, 100)
    for i in range(1, 5):
        tr.step(clip.frames[i], 100 + 2 * i)   # every other frame: gaps are allowed
    res = tr.result()
    assert set(res) == {"white", "yellow", "red"}
    for bid, ta in res.items():
        assert isinstance(ta, TrackArrays) and ta.id == bid
        assert ta.frames.dtype == np.int64 and list(ta.frames) == [100, 102, 104, 106, 108]
        assert ta.xy_px.shape == (5, 2) and ta.xy_px.dtype == np.float64
        assert ta.z_mm.shape == (5,) and ta.potted.dtype == bool and ta.uncertain.dtype == bool
    np.testing.assert_allclose(res["white"].xy_px[0], clip.truth["white"][0])
    q = tr.quality()
    assert q["mode"] == mode and set(q["uncertain_frames"]) == set(res)
    assert 0.0 <= q["confidence"] <= 1.0 and isinstance(q["swaps_corrected"], int)


@pytest.mark.parametrize("mode", ["paper", "shipped"])
def test_same_seed_same_result(mode):
    clip = _small_scene(5, seed=3)
    p = getattr(MoltParams, mode)("carom", clip.px_per_mm, cue_trackers=300, other_trackers=80)
    a = run_tracker(p, clip.frames, clip.balls, clip.geom, seed=5).result()
    b = run_tracker(p, clip.frames, clip.balls, clip.geom, seed=5).result()
    for bid in a:
        np.testing.assert_array_equal(a[bid].xy_px, b[bid].xy_px)
    if mode == "paper":
        c = run_tracker(p, clip.frames, clip.balls, clip.geom, seed=6).result()
        assert any(not np.array_equal(a[k].xy_px, c[k].xy_px) for k in a)


# ---------------------------------------------------------------- behaviour

def _errors(res, truth):
    return {bid: np.linalg.norm(res[bid].xy_px - truth[bid], axis=1) for bid in res}


def test_shipped_follows_a_moving_ball_sub_pixel_and_keeps_still_balls_still():
    clip = disc_clip("snooker", n_frames=14, seed=2, n_moving=1, speed_px=(9.0, 11.0))
    res = run_tracker(MoltParams.shipped("snooker", clip.px_per_mm), clip.frames, clip.balls, clip.geom).result()
    err = _errors(res, clip.truth)
    assert err["white"].mean() < 0.5 and err["white"].max() < 1.5
    r = clip.balls[0][4]
    for bid, ta in res.items():
        # (the clip has no ball physics: the white may pass through a ball; those are left out)
        if bid != "white" and np.linalg.norm(clip.truth["white"] - ta.xy_px[0], axis=1).min() > 4 * r:
            assert np.all(ta.xy_px == ta.xy_px[0]), bid       # locked: no jitter at all
            assert err[bid].max() < 0.2 and not ta.uncertain.any()
    paper = run_tracker(MoltParams.paper("snooker", clip.px_per_mm), clip.frames, clip.balls, clip.geom).result()
    perr = _errors(paper, clip.truth)
    assert perr["white"].mean() > 2 * err["white"].mean() + 0.3   # the paper: whole-pixel windows, no refinement


def test_identical_balls_keep_their_identities_when_one_rolls_past_the_other():
    ren = DiscRenderer("snooker")
    r = ren.radius_px("red_1")
    n = 16
    still = np.tile([[300.0, 240.0]], (n, 1))
    # red_2 rolls past red_1 at 2.3 radii, then on: a neighbour's window is just as red
    t = np.arange(n)
    rolling = np.column_stack([260.0 + 5.5 * t, np.full(n, 240.0 + 2.3 * r)])
    tracks = {"red_1": ("red", still), "red_2": ("red", rolling)}
    frames = scene_frames(ren, tracks, n, np.random.default_rng(0))
    # the rolling ball was set moving before the clip: as far as the tracker knows, it was hit
    p = MoltParams.shipped("snooker", ren.ppm)
    tr = MoltTracker(p)
    tr.reset(frames[0], reset_list(ren, tracks), ren.geom, 0, moving={"red_2": (5.5, 0.0)})
    for i in range(1, n):
        tr.step(frames[i], i)
    res = tr.result()
    err = _errors(res, {k: v[1] for k, v in tracks.items()})
    assert err["red_1"].max() < 0.3
    assert err["red_2"].max() < 1.5
    assert not res["red_1"].uncertain.any() and not res["red_2"].uncertain.any()


def _rolling_scene(speed_radii, n=10):
    """Carom, the white and the red at rest, the yellow rolling ``speed_radii`` radii a frame."""
    ren = DiscRenderer("carom")
    v = np.array([0.8, 0.6]) * speed_radii * ren.radius_px("yellow")
    t = np.arange(n)
    tracks = {"white": ("white", np.tile([[200.0, 300.0]], (n, 1))),
              "yellow": ("yellow", np.column_stack([250.0 + v[0] * t, 150.0 + v[1] * t])),
              "red": ("red", np.tile([[450.0, 320.0]], (n, 1)))}
    return ren, tracks, scene_frames(ren, tracks, n, np.random.default_rng(0)), (float(v[0]), float(v[1]))


def _run_from(p, ren, tracks, frames, moving):
    tr = MoltTracker(p)
    tr.reset(frames[0], reset_list(ren, tracks), ren.geom, 0, moving=moving)
    for i in range(1, len(frames)):
        tr.step(frames[i], i)
    return tr.result()


@pytest.mark.parametrize("speed_radii", [0.5, 2.0])
def test_a_ball_rolling_at_the_reset_is_followed_from_the_first_frame(speed_radii):
    """A recording cut in mid-shot: told which ball rolls and how fast, the shipped tracker
    starts it unlocked with its velocity and sees it on every frame; taken for still (the
    default), it is held at its reset place and lost for the first frames (measured: uncertain
    at frames 2-4 at half a radius a frame, 4 px behind at frame 1; 1-3 at two radii)."""
    ren, tracks, frames, v = _rolling_scene(speed_radii)
    p = MoltParams.shipped("carom", ren.ppm)
    res = _run_from(p, ren, tracks, frames, {"yellow": v})
    err = _errors(res, {k: xy for k, (_c, xy) in tracks.items()})
    assert not any(ta.uncertain.any() for ta in res.values())
    assert err["yellow"].max() < 0.5, err["yellow"]
    for bid in ("white", "red"):   # the balls at rest stay locked where they rest
        assert np.all(res[bid].xy_px == res[bid].xy_px[0]) and err[bid].max() < 0.2, bid
    still = _run_from(p, ren, tracks, frames, None)
    assert still["yellow"].uncertain[1:5].any()


def test_the_paper_faithful_tracker_ignores_which_balls_roll():
    ren, tracks, frames, v = _rolling_scene(1.0, n=4)
    p = MoltParams.paper("carom", ren.ppm, cue_trackers=200, other_trackers=60)
    a = _run_from(p, ren, tracks, frames, {"yellow": v})
    b = _run_from(p, ren, tracks, frames, None)
    for bid in a:
        np.testing.assert_array_equal(a[bid].xy_px, b[bid].xy_px)


def test_ball_under_an_arm_is_held_uncertain_and_found_again():
    ren = DiscRenderer("blackball")
    n = 12
    tracks = {"white": ("white", np.tile([[200.0, 200.0]], (n, 1))),
              "red_1": ("red", np.tile([[400.0, 300.0]], (n, 1)))}
    arm = (385, 280, 430, 320, (90, 120, 170))  # a skin-coloured box over red_1
    boxes = {f: [arm] for f in range(4, 8)}
    frames = scene_frames(ren, tracks, n, np.random.default_rng(1), boxes)
    tr = run_tracker(MoltParams.shipped("blackball", ren.ppm), frames, reset_list(ren, tracks), ren.geom)
    res = tr.result()
    assert list(np.flatnonzero(res["red_1"].uncertain)) == [4, 5, 6, 7]
    assert np.abs(res["red_1"].xy_px - [400.0, 300.0]).max() < 0.3   # held where it was, then found there
    q = tr.quality()
    assert q["uncertain_frames"]["red_1"] == [4, 5, 6, 7] and q["lost_recovered"] == 1
    assert q["confidence"] < 1.0


def test_ball_rolling_into_a_pocket_is_potted_from_the_mouth_and_z_sinks():
    ren = DiscRenderer("snooker")
    geom = ren.geom
    n = 14
    pocket = geom.mm_to_px(np.array([[1854.0, 935.0]]))[0]           # bottom-right corner
    start = geom.mm_to_px(np.array([[1500.0, 700.0]]))[0]
    t = np.arange(n)[:, None]
    path = start + (pocket - start) * np.clip(t / 9.0, 0, 1.2)
    vis = np.linalg.norm(path - pocket, axis=1) > 43.0 * ren.ppm      # gone once inside the mouth
    frames = []
    rng = np.random.default_rng(2)
    for f in range(n):
        balls = [(300.0, 200.0, ren.radius_px("white"), "white")]
        if vis[f]:
            balls.append((path[f, 0], path[f, 1], ren.radius_px("pink"), "pink"))
        frames.append(ren.frame([balls], rng))
    reset = [("white", "white", 300.0, 200.0, ren.radius_px("white")),
             ("pink", "pink", float(path[0, 0]), float(path[0, 1]), ren.radius_px("pink"))]
    p = MoltParams.shipped("snooker", ren.ppm)
    tr = MoltTracker(p)
    tr.reset(frames[0], reset, geom, 0)
    tr._core.ball_i[1, 10] = 0  # the pink is already rolling (unlocked, velocity known)
    tr._core.ball_f[1, 2:4] = (path[1] - path[0])
    for i in range(1, n):
        tr.step(frames[i], i)
    pink = tr.result()["pink"]
    first_gone = int(np.flatnonzero(~vis)[0])
    assert int(np.flatnonzero(pink.potted)[0]) == first_gone
    assert np.all(pink.potted[first_gone:]) and pink.z_mm[-1] <= -51.0 + 1e-9
    assert not pink.uncertain[first_gone:].any()
    assert not tr.result()["white"].potted.any()


def test_paper_mode_sinks_a_ball_over_a_pocket():
    ren = DiscRenderer("blackball")
    corner = ren.geom.mm_to_px(np.array([[20.0, 20.0]]))[0]          # a ball sitting in the jaws
    tracks = {"black": ("black", np.tile(corner, (25, 1))), "white": ("white", np.tile([[300.0, 250.0]], (25, 1)))}
    frames = scene_frames(ren, tracks, 25, np.random.default_rng(3))
    p = MoltParams.paper("blackball", ren.ppm, cue_trackers=100, other_trackers=100)
    res = run_tracker(p, frames, reset_list(ren, tracks), ren.geom).result()
    z = res["black"].z_mm
    assert z[0] == 0.0 and np.all(np.diff(z) <= 0) and z[-1] <= -57.0
    assert res["black"].potted[-1] and not res["black"].potted[0]
    assert not res["white"].potted.any()


def test_a_still_ball_under_an_arm_for_long_stays_held_and_is_not_put_on_something_red():
    """Blackball hard shot02: an arm lay over a still red for 40 frames and the tracker, searching
    wide for it after a few lost frames, put it on the arm and dragged it 75 px; nothing touched it,
    so it is held where it rests (uncertain) until it is seen there again."""
    ren = DiscRenderer("blackball")
    n = 24
    tracks = {"white": ("white", np.tile([[200.0, 200.0]], (n, 1))),
              "red_1": ("red", np.tile([[400.0, 300.0]], (n, 1)))}
    arm = (385, 280, 430, 320, (90, 120, 170))        # a skin-coloured box over red_1
    sleeve = (436, 318, 452, 334, (40, 40, 175))      # a red patch beside it, about a ball's size
    boxes = {f: [arm, sleeve] for f in range(4, 20)}
    frames = scene_frames(ren, tracks, n, np.random.default_rng(1), boxes)
    tr = run_tracker(MoltParams.shipped("blackball", ren.ppm), frames, reset_list(ren, tracks), ren.geom)
    res = tr.result()
    assert list(np.flatnonzero(res["red_1"].uncertain)) == list(range(4, 20))
    assert np.abs(res["red_1"].xy_px - [400.0, 300.0]).max() < 0.3
