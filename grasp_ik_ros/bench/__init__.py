"""Benchmarks that print numbers: ``make bench`` (report), the node round trip, database scaling."""
