"""Occupancy mapping with known poses (log-odds)."""
