"""ISO 13855 baseline: the Cartesian velocity model with the standard's 1.6 m/s approach speed.

Pereira & Althoff (2017), section IV: "we parameterise the Cartesian velocity model from
Sec. III-B.3 with the maximum speed of the upper body from ISO Standard 13855, 1.6 m/s, and
check whether the arm is contained in this occupancy". Every skeleton point gets
``v_max = 1.6 m/s`` (eq. 4 with eqs. 2-3, the same body geometry and measurement errors as
:mod:`.cartesian`). Conservative only if no body point moves faster than 1.6 m/s -- which
real arm motion violates (the paper's Table I, and the conformance command here).
"""

from __future__ import annotations

from safe_traj.human.occupancy.cartesian import (
    ISO13855_APPROACH_SPEED, CartesianParameters, CartesianPredictor, PointLimits,
)


class Iso13855Predictor(CartesianPredictor):
    """Predictor ``"iso"``: Γ_VEL with every point's speed bounded by ``approach_speed`` (m/s)."""

    def __init__(self, approach_speed: float = ISO13855_APPROACH_SPEED,
                 params: CartesianParameters | None = None) -> None:
        """``params`` supplies the body geometry and measurement errors (default pereira2017);
        every point's speed bound is replaced by ``approach_speed``."""
        if params is None:
            base = CartesianParameters.iso13855(approach_speed)
        else:
            base = params._replace(**{p: PointLimits(approach_speed, lim.a_max)
                                      for p, lim in params.point_limits().items()})
        super().__init__(base, models=("vel",), name="iso", labels={"vel": "iso"})
        self.approach_speed = float(approach_speed)
