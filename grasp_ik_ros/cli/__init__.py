"""The ``grasp-ik`` command line: solve, record, show."""
