"""Strict JSON output (RFC 8259 has no NaN): every ``--json`` and metrics file of the project.

``clean`` maps non-finite floats (not measured, not defined) to null in nested dicts, lists
and tuples; ``dumps`` then refuses anything non-finite that is left.  ``json.dumps``'s own
``default=`` hook cannot do this: it is never called for floats.
"""
from __future__ import annotations

import json
import math


def clean(v):
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [clean(x) for x in v]
    return v


def dumps(obj, **kw) -> str:
    """``json.dumps(clean(obj), allow_nan=False, **kw)``; pass ``default=str`` to stringify the rest."""
    return json.dumps(clean(obj), allow_nan=False, **kw)
