"""The published numbers of Tipaldi, Meyer-Delius & Burgard, IJRR 32(14), 2013, Sec. 6 (seed
``003_1370c948119d7c26.txt``), as data for side-by-side reports.

Table 1 (global localization, 10,000 particles): per data set ``(success rate, Error² [m²], σ² [m⁴])``; the
paper reports success *relative to MCL-GT* (which is 100 % by definition) and merges MCL-TM into MCL-S.
Table 2 (position tracking, 500 particles): ``(failure rate, Error², σ²)``.  Rates are fractions (0.5 = 50 %).
Memory (Sec. 6.2): local maps of about 250 cells, average mixing time k = 10; RBPF-HMM about 24 MB (global)
and 5 MB (tracking) against 16 GB and a little less than 1 GB for an RBPF with one grid per particle, on a
369 × 456 map at 0.1 m.  Figs. 7, 9, 12 and 13 are bar charts and curves without published numbers; the
text says: RBPF-HMM beats MCL-S/MCL-TM (Figs. 7, 9), Static + Rejection is worse than Static + Robust, which
is worse than MCL-S, which is worse than RBPF-HMM (Fig. 12), and experience maps with N = 1 come close to
RBPF-HMM while larger N are much worse, more so with the tight thresholds (Fig. 13).
"""

#: Table 1: data set -> method -> (success, Error² [m²], σ²).  "mcl-s" is the paper's "MCL-S / MCL-TM".
TABLE1 = {
    "01": {"mcl-gt": (1.00, 0.21, 0.36), "rbpf-hmm": (0.50, 0.26, 0.36), "mcl-s": (0.50, 0.26, 0.18)},
    "02": {"mcl-gt": (1.00, 0.19, 0.29), "rbpf-hmm": (0.40, 0.10, 0.08), "mcl-s": (0.33, 0.13, 0.09)},
    "03": {"mcl-gt": (1.00, 0.13, 0.19), "rbpf-hmm": (0.80, 0.10, 0.29), "mcl-s": (0.52, 0.19, 0.17)},
    "04": {"mcl-gt": (1.00, 0.04, 0.03), "rbpf-hmm": (0.60, 0.08, 0.14), "mcl-s": (0.53, 0.15, 0.19)},
    "05": {"mcl-gt": (1.00, 0.07, 0.18), "rbpf-hmm": (0.54, 0.07, 0.09), "mcl-s": (0.35, 0.15, 0.18)},
    "06": {"mcl-gt": (1.00, 0.02, 0.01), "rbpf-hmm": (0.87, 0.02, 0.02), "mcl-s": (0.45, 0.06, 0.02)},
    "07": {"mcl-gt": (1.00, 0.06, 0.08), "rbpf-hmm": (0.59, 0.12, 0.22), "mcl-s": (0.43, 0.14, 0.20)},
    "08": {"mcl-gt": (1.00, 0.05, 0.10), "rbpf-hmm": (0.71, 0.03, 0.02), "mcl-s": (0.28, 0.03, 0.01)},
    "09": {"mcl-gt": (1.00, 0.02, 0.01), "rbpf-hmm": (0.53, 0.12, 0.22), "mcl-s": (0.31, 0.06, 0.02)},
    "10": {"mcl-gt": (1.00, 0.14, 0.28), "rbpf-hmm": (0.62, 0.13, 0.31), "mcl-s": (0.34, 0.30, 1.01)},
    "11": {"mcl-gt": (1.00, 0.11, 0.11), "rbpf-hmm": (0.38, 0.15, 0.21), "mcl-s": (0.26, 0.24, 0.29)},
    "12": {"mcl-gt": (1.00, 0.19, 0.32), "rbpf-hmm": (0.20, 0.16, 0.14), "mcl-s": (0.22, 0.27, 0.38)},
    "Average": {"mcl-gt": (1.00, 0.11, 0.19), "rbpf-hmm": (0.52, 0.11, 0.18), "mcl-s": (0.36, 0.17, 0.22)},
}
# The paper's one column "MCL-S / MCL-TM" ("in global localization, MCL-TM relies on MCL-S before convergence,
# hence we aggregate the two results"): the same published numbers stand beside our MCL-TM rows.
for _row in TABLE1.values():
    _row["mcl-tm"] = _row["mcl-s"]
del _row

#: Table 2: data set -> method -> (failure, Error² [m²], σ²).
TABLE2 = {
    "01": {"mcl-gt": (0.00, 0.04, 0.01), "rbpf-hmm": (0.03, 0.09, 0.03), "mcl-s": (0.05, 0.18, 0.07), "mcl-tm": (0.00, 0.25, 0.16)},
    "02": {"mcl-gt": (0.00, 0.03, 0.01), "rbpf-hmm": (0.04, 0.08, 0.05), "mcl-s": (0.24, 0.18, 0.10), "mcl-tm": (0.00, 0.16, 0.04)},
    "03": {"mcl-gt": (0.00, 0.04, 0.01), "rbpf-hmm": (0.02, 0.05, 0.04), "mcl-s": (0.10, 0.09, 0.04), "mcl-tm": (0.12, 0.63, 0.45)},
    "04": {"mcl-gt": (0.00, 0.02, 0.01), "rbpf-hmm": (0.00, 0.04, 0.01), "mcl-s": (0.10, 0.08, 0.02), "mcl-tm": (0.29, 0.63, 0.51)},
    "05": {"mcl-gt": (0.00, 0.02, 0.01), "rbpf-hmm": (0.03, 0.03, 0.04), "mcl-s": (0.13, 0.06, 0.02), "mcl-tm": (0.01, 0.51, 0.31)},
    "06": {"mcl-gt": (0.00, 0.02, 0.01), "rbpf-hmm": (0.02, 0.02, 0.01), "mcl-s": (0.26, 0.09, 0.12), "mcl-tm": (0.00, 0.21, 0.05)},
    "07": {"mcl-gt": (0.00, 0.02, 0.01), "rbpf-hmm": (0.00, 0.03, 0.01), "mcl-s": (0.34, 0.07, 0.01), "mcl-tm": (0.01, 0.44, 0.24)},
    "08": {"mcl-gt": (0.00, 0.02, 0.01), "rbpf-hmm": (0.02, 0.02, 0.01), "mcl-s": (0.35, 0.09, 0.15), "mcl-tm": (0.35, 0.59, 0.56)},
    "09": {"mcl-gt": (0.00, 0.02, 0.01), "rbpf-hmm": (0.04, 0.03, 0.01), "mcl-s": (0.37, 0.07, 0.16), "mcl-tm": (0.04, 0.49, 0.31)},
    "10": {"mcl-gt": (0.00, 0.02, 0.01), "rbpf-hmm": (0.00, 0.03, 0.01), "mcl-s": (0.36, 0.09, 0.10), "mcl-tm": (0.00, 0.32, 0.12)},
    "11": {"mcl-gt": (0.00, 0.03, 0.01), "rbpf-hmm": (0.01, 0.05, 0.02), "mcl-s": (0.42, 0.10, 0.05), "mcl-tm": (0.01, 0.47, 0.28)},
    "12": {"mcl-gt": (0.00, 0.03, 0.01), "rbpf-hmm": (0.05, 0.06, 0.01), "mcl-s": (0.44, 0.15, 0.20), "mcl-tm": (0.00, 0.23, 0.04)},
    "Average": {"mcl-gt": (0.00, 0.03, 0.01), "rbpf-hmm": (0.02, 0.04, 0.02), "mcl-s": (0.27, 0.10, 0.08), "mcl-tm": (0.07, 0.41, 0.25)},
}

#: Sec. 6.2, memory and local maps.
MEMORY = {
    "map_cells": (369, 456), "resolution_m": 0.1,
    "local_map_cells_mean": 250, "mixing_time_steps": 10,
    "rbpf_hmm_bytes": {"global": 24e6, "tracking": 5e6},
    "full_grid_rbpf_bytes": {"global": 16e9, "tracking": 1e9},
    "particles": {"global": 10_000, "tracking": 500},
}


def paper_average(table: dict, method: str):
    """The ``Average`` row of ``table`` for ``method`` (or None)."""
    return table["Average"].get(method)
