"""Imitation metrics against the demonstrator, and the baselines the solver is measured against."""
