"""RBPF-HMM: the lifelong localizer (Tipaldi et al. 2013) with per-particle mixing-time local maps."""
