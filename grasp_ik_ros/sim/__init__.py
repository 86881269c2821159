"""Simulation: the object database, the simulated demonstrator, random grasps and pictures."""
