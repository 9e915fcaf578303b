"""Hypothesis strategies for the file loaders (issue 31): one place for all of them.

A generated document is a shipped, valid one with 1-4 mutations, each at a path drawn from the
document's own tree: a value replaced by a nasty one (None, a bool, a huge or negative integer,
+-inf, NaN, 1e308, a YAML-1.1 string like "1e12", a long string, a list, a mapping), a key deleted,
an unknown key added, or a mapping replaced by a scalar.  Mutating real documents reaches the
loaders' deep checks (a field of a field of a section) that random documents never would; the nasty
values are the ones a typo, a copy-paste or a YAML surprise produces.
"""
from __future__ import annotations

import copy
import math

from hypothesis import strategies as st

NASTY_SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2 ** 70), max_value=2 ** 70),
    st.sampled_from([0, -1, 1, 2 ** 31, 2 ** 63, 10 ** 12, -(10 ** 12)]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.inf, -math.inf, math.nan, 1e308, -1e308, 1e-308, 0.0, -0.0, 1e12, -1e12]),
    st.sampled_from(["", "1e12", ".nan", "nan", "inf", "-1", "true", "lockstep", "realtime", "table_3_1",
                     "scenarios/ch4_slow_desmo_bc.yaml", "x" * 300, "\x00", "../../../etc/passwd"]),
    st.text(max_size=12),
)
NASTY = st.one_of(
    NASTY_SCALARS,
    st.lists(NASTY_SCALARS, max_size=4),
    st.dictionaries(st.sampled_from(["a", "type", "params", "values", "ros__parameters", "1"]), NASTY_SCALARS,
                    max_size=3),
)


def paths(doc, prefix=()) -> list:
    """Every path into ``doc`` (mapping keys and list indices), the root's children first."""
    out = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append(prefix + (k,))
            out += paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out.append(prefix + (i,))
            out += paths(v, prefix + (i,))
    return out


def _parent(doc, path):
    for k in path[:-1]:
        doc = doc[k]
    return doc


@st.composite
def mutated(draw, base, max_mutations: int = 4):
    """``base`` (a parsed document) with 1..max_mutations mutations; returns (document, what was done)."""
    doc = copy.deepcopy(base)
    done = []
    for _ in range(draw(st.integers(1, max_mutations))):
        ps = paths(doc)
        if not ps:
            break
        path = draw(st.sampled_from(ps))
        parent = _parent(doc, path)
        key = path[-1]
        op = draw(st.sampled_from(["replace", "replace", "replace", "delete", "add", "scalarise"]))
        if op == "delete" and isinstance(parent, dict):
            del parent[key]
        elif op == "add" and isinstance(parent, dict):
            parent[draw(st.sampled_from(["bogus", "Type", "paramz", "ros__parameters", "run"]))] = draw(NASTY)
        elif op == "scalarise" and isinstance(parent[key], (dict, list)):
            parent[key] = draw(NASTY_SCALARS)
        else:
            op = "replace"
            parent[key] = draw(NASTY)
        done.append((op, ".".join(map(str, path))))
    return doc, done


def whole_nasty():
    """A document that is not a mapping at all, or an empty one."""
    return st.one_of(NASTY_SCALARS, st.lists(NASTY_SCALARS, max_size=3), st.just({}))
