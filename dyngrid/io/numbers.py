"""What a number is in dyngrid's text formats (CARMEN, TUM, relation files).

A plain decimal, optionally signed, with an optional exponent.  Python's ``float`` also accepts ``1_0``,
``nan``, ``inf`` and ``infinity``; none of those is a valid reading, pose or timestamp, so the readers check
tokens against :data:`NUMBER` before converting them.
"""

from __future__ import annotations

import re

NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\Z")


def is_number(text: str) -> bool:
    """Whether ``text`` is a plain decimal number (see :data:`NUMBER`)."""
    return bool(NUMBER.match(text))
