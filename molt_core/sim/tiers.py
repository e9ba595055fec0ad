"""Rendering tiers: how hard the simulated camera and player make the tracker's job."""
from dataclasses import dataclass, replace

TIERS = ("clean", "realistic", "hard", "halfrate", "looks")


@dataclass(frozen=True)
class TierParams:
    """Camera and scene degradations of one tier.

    exposure_s: shutter time (motion blur spans it). noise_sigma: sensor noise in 8-bit levels
    at mid grey. jpeg_quality: 0 for no compression, else the MJPEG quality (1-100).
    vignetting: fractional darkening at the frame corners. flicker: 100 Hz lamp intensity
    modulation amplitude (mains 50 Hz). uneven_light: amplitude of a smooth light gradient.
    arm: whether a player's cue and arm appear. arm_reach: how far over the table the arm
    reaches (1 normal, larger reaches further and occludes more). k1: radial distortion.
    speed_mps: (lo, hi) cue ball speed range for ordinary shots; break_speed_mps for breaks.
    lens_blur_sigma_px: optical blur before the sensor. white_balance: largest per-channel
    white-balance error (fraction). saturation: colour saturation factor of the camera.
    picture_every: the camera takes a picture every this many frames of the file and the
    frames between show it again (2: a 10 fps camera in a 20 fps file; the truth stays at
    every frame's own time). look: the look drawn per seed (molt_core.sim.looks: ``tier``
    for the tier's own, ``random`` for a randomised one).
    """

    name: str
    exposure_s: float
    noise_sigma: float
    jpeg_quality: int
    vignetting: float
    flicker: float
    uneven_light: float
    arm: bool
    arm_reach: float
    k1: float
    speed_mps: tuple
    break_speed_mps: tuple
    lens_blur_sigma_px: float
    white_balance: float = 0.0
    saturation: float = 1.0
    picture_every: int = 1
    look: str = "tier"


def tier_params(name: str) -> TierParams:
    """The parameters of ``clean``, ``realistic``, ``hard``, ``halfrate`` (realistic, every
    picture shown twice) or ``looks`` (realistic over a randomised look per seed); ValueError
    naming the allowed ones."""
    if name == "clean":
        return TierParams("clean", 0.004, 0.0, 0, 0.0, 0.0, 0.0, False, 0.0, 0.0, (0.5, 3.0), (3.0, 4.0), 0.0, 0.0, 1.0)
    if name == "realistic":
        return TierParams("realistic", 0.025, 2.5, 75, 0.18, 0.25, 0.06, True, 1.0, 0.0, (0.5, 4.0), (3.5, 5.0), 0.6, 0.04, 0.9)
    if name == "hard":
        return TierParams("hard", 0.045, 4.0, 55, 0.28, 0.35, 0.18, True, 1.6, -0.03, (1.0, 6.0), (4.5, 6.0), 0.8, 0.08, 0.82)
    if name == "halfrate":
        # the realistic camera at half the file's rate: every picture shown twice
        return replace(tier_params("realistic"), name="halfrate", picture_every=2)
    if name == "looks":
        # the realistic camera and player over a randomised look per seed (cloth, balls, lamps, camera)
        return replace(tier_params("realistic"), name="looks", look="random")
    raise ValueError(f"unknown tier {name!r}; allowed: {', '.join(TIERS)}")
