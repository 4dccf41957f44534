"""Sheepdog planner: pure algorithms on numpy arrays (no I/O, no simulator, no server).

image -> particles -> group contour -> Fourier contour -> cohesion -> action tree -> MPC.
"""
