"""Exact stability of the sampled closed loop: frozen modes, periodic switching, dwell maps."""
