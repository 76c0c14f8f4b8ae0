"""Command-line interface: a thin layer over the library (evo style: each command a parser and a run)."""
