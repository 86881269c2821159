"""Spatial robots from their URDF: kinematics, hand descriptions, mounting, and a numeric partial IK."""
