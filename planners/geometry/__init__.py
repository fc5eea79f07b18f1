"""Geometry of the corridors: Bezier control points and separating directions, the halfspace
library around nominal trajectories, and the margins (each written once)."""
