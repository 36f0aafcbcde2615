"""The human side: kinematic model, limits, reachable occupancy predictors, state estimation."""
