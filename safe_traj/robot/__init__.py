"""The robot side: kinematic model and link capsules, safety constraints, QP controller."""
