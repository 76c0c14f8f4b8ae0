"""YAML as dyngrid reads it: PyYAML's safe loader with YAML 1.2's numbers and no duplicate keys.

PyYAML implements YAML 1.1, where a float needs a decimal point: ``resolution: 5e-2`` would be the *string*
``"5e-2"``.  YAML 1.2 (and every other YAML library today: ruamel, yaml-cpp as ROS uses it) reads it as the
number 0.05; :class:`Loader` does too.  A mapping that repeats a key (two ``name:`` lines) is an error naming
the line of the second one, where PyYAML would silently keep the last value.
"""

from __future__ import annotations

import re

import yaml

#: YAML 1.2 core-schema floats that YAML 1.1 reads as strings: an exponent without a decimal point.
_EXP_FLOAT = re.compile(r"^[-+]?[0-9]+[eE][-+]?[0-9]+$")


class Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` with YAML 1.2 exponent floats and duplicate keys refused."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            self.flatten_mapping(node)
            seen = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                try:
                    dup = key in seen
                except TypeError:  # an unhashable key: SafeLoader reports it
                    break
                if dup:
                    raise yaml.constructor.ConstructorError(
                        "while constructing a mapping", node.start_mark, f"duplicate key {key!r}",
                        key_node.start_mark)
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


Loader.add_implicit_resolver("tag:yaml.org,2002:float", _EXP_FLOAT, list("-+0123456789"))


def safe_load(text):
    """``yaml.safe_load`` with :class:`Loader`."""
    return yaml.load(text, Loader=Loader)  # noqa: S506 - Loader is a SafeLoader
