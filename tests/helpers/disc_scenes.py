"""Small rendered scenes for tracker tests: frames of DiscRenderer balls along given paths, and
the reset list the tracker starts from (used by test_molt and test_molt_held)."""


def scene_frames(ren, tracks, n, rng, boxes=None):
    """n frames of ``ren`` (a molt_core.tracker.bench.DiscRenderer). tracks: {id: (colour, (n, 2)
    centres px)}; boxes: {frame: [occluding box, ...]}; rng: a numpy Generator (the noise)."""
    frames = []
    for f in range(n):
        balls = [(xy[f, 0], xy[f, 1], ren.radius_px(bid), colour) for bid, (colour, xy) in tracks.items()]
        frames.append(ren.frame([balls], rng, boxes=(boxes or {}).get(f, ())))
    return frames


def reset_list(ren, tracks):
    """(id, colour, x, y, radius px) of every ball at its first position: MoltTracker.reset's list."""
    return [(bid, colour, float(xy[0, 0]), float(xy[0, 1]), ren.radius_px(bid)) for bid, (colour, xy) in tracks.items()]
