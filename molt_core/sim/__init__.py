"""The simulator: physically plausible shots rendered as an overhead camera sees them, with
exact ground truth (see docs/CONTRACTS.md, "Simulator")."""
from molt_core.sim.session import SimClip, SimSession, simulate_session, simulate_shot
from molt_core.sim.tiers import TIERS, TierParams, tier_params

__all__ = ["SimClip", "SimSession", "simulate_shot", "simulate_session", "TIERS", "TierParams", "tier_params"]
