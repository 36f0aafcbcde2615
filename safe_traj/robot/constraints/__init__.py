"""Linear constraints on the joint acceleration command u of one 4 ms tick.

- :mod:`.joint_limits`: joint position (with braking look-ahead), velocity and acceleration
  limits as one box on u (Ragaglia et al. eqs. 66d-f);
- :mod:`.cartesian`: TCP velocity and acceleration limits (eqs. 66g-h);
- :mod:`.safety`: the safety rows of eqs. (12)/(15)-(16) per link capsule and obstacle
  vertex (eq. 66i), with exact pre-processing.

Each kind also implements the one interface of :mod:`.base`,
``compute_qp_inequalities(data, dt) -> (G, lower, upper)``.
"""

from safe_traj.robot.constraints.base import QPConstraint
from safe_traj.robot.constraints.cartesian import CartesianConstraint, CartesianLimits, tcp_rows
from safe_traj.robot.constraints.joint_limits import JointLimitConstraint, joint_box
from safe_traj.robot.constraints.safety import SafetyConstraint, SafetyConstraintBuilder, SafetyParameters, SafetyRows

__all__ = ["QPConstraint", "CartesianConstraint", "CartesianLimits", "tcp_rows", "JointLimitConstraint", "joint_box",
           "SafetyConstraint", "SafetyConstraintBuilder", "SafetyParameters", "SafetyRows"]
