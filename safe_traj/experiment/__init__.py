"""The experiment side: scenario, closed-loop simulation, metrics, viewer, campaigns."""
