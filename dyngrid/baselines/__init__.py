"""Baselines of the paper beyond plain MCL: temporary maps (MCL-TM) and experience maps."""
