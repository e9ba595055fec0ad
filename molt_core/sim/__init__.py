"""The simulator: physically plausible shots rendered as the overhead camera sees them, with
exact ground truth (docs/CONTRACTS.md, "Simulator").

    from molt_core.sim import simulate_shot, simulate_session
    clip = simulate_shot("snooker", seed=3, tier="realistic", frame_size=(640, 480), fps=20.0)
    session = simulate_session("blackball", seed=1, shots=3)
    from molt_core.sim.live import LiveTable            # frame by frame, endless by default

The table is the modality's TableSpec (pass a Modality for a non-preset one): with the pocket
set-back (``*_pocket_setback_mm``) a ball drops where its centre enters the moved hole, the
cushions end (jaws, the drawn mouth) about each pocket's cushion point, as
``molt_core.insights.pockets.jaw_points`` reads them.

Clock: frame i's exposure is centred on t = i / fps. A clip opens with ~1 s of still table (the
player coming in, in tiers with an arm), then the strike, the motion, and ~1 s of stillness.

Truth (``clip.truth``, a ``molt_core.shot.ShotTrack``, molt-shot/1): every ball on the table at
the strike, every frame.
- ``xy_px``: the ball centre at mid-exposure through the rendering camera, lens distortion
  included, (0, 0) the centre of the top-left pixel. It is the projection of the ball's 3D
  centre (a radius above the baize), which is where the blob is drawn; mapping it through the
  baize homography lands up to ~4 px (~13 mm at 640 px) outwards of ``xy_mm`` near the
  cushions: that is parallax, not error.
- ``xy_mm``: table mm, origin at the baize corner ``corners_px[0]`` names, x along the long side.
- ``z_mm``: 0 on the baize, falling to minus a diameter as a potted ball sinks (~0.18 s);
  ``potted`` from the first frame after the pot time, for ever after.
- ``corners_px``: the projected baize corners, clockwise from the top-left.
- ``extra``: ``events`` (strike, collision, cushion with ``cushion`` top/right/bottom/left,
  pot with ``pocket`` as in TableSpec.pockets(), rest; ``frame = round(t_s * fps)``),
  ``start_frame`` (first frame whose exposure centre is after the strike), ``end_frame``
  (first frame whose exposure centre sees every ball still, sinking included), and ``sim``:
  seed, tier, layout (rack/midgame), strike (speed, direction, spin, target, pocket), camera
  (K, dist_coeffs, rotation, centre_mm), exposure_s, baize_rgb, ``ball_speed_mps`` (per ball, per
  frame), ``distance_mm`` (per ball, whole shot), ``occluded`` (per ball, [frame, fraction of
  the ball covered by the player]) and ``placed`` (balls put back on the table before the shot).

Looks (``look=`` of simulate_shot / simulate_session / LiveTable, or the ``looks`` tier):
``molt_core.sim.looks`` draws from the seed the cloth, the balls' albedo, gloss and diameter,
1-4 lamps and the camera's exposure, noise, white balance, JPEG quality and defocus; the truth's
``sim.look`` records them. Without a look a tier renders exactly as it always has.

Sessions (``style="calm"``, the default, or ``style="club"``: molt_core.sim.club, the next player
leaning in soon after the stop, passers-by, balls put back by hand, quick follow-ups, with
``ClubOptions`` forcing behaviours on or off): ``session.shots`` are such truths in session frame indices (from up to 2 s before the
strike to up to 2 s after the stop, never reaching into a neighbour shot's table);
``session.disturbances`` lists ``lights`` (whole-frame brightness step, ``gain``), ``arm`` (a
player over the table, no strike) and ``ball_placed``, each with frame_start / frame_end; club
sessions add ``respot`` and ``ball_in_hand`` (a ball carried by hand: ball, pick_frame,
place_frame, from_mm, to_mm, from_pocket) and ``passer_by``, and ``session.extra["club"]`` (the
options, what happened, each striker's enter/address/strike/leave/gone frames).
"""
from molt_core.sim.session import SimClip, SimSession, simulate_session, simulate_shot
from molt_core.sim.tiers import TIERS, TierParams, tier_params

__all__ = ["SimClip", "SimSession", "simulate_shot", "simulate_session", "TIERS", "TierParams", "tier_params"]
