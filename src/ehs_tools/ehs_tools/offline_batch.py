"""``./ehs batch``: the offline batch (ehs_runtime.batch) here or under PyPy.

    ./ehs batch [--pypy] [--json] [--duration S] [--repeat N] SCENARIO.yaml ...

Without ``--pypy`` the batch runs in this interpreter; with it, the same source under the PyPy
venv of ``./ehs setup`` (ehs_tools.pypy): 4-5x faster, the same numbers to the bit.
"""
from __future__ import annotations

import sys


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--pypy" not in argv:
        from ehs_runtime.batch import main as batch_main
        return batch_main(argv)
    from . import pypy
    return pypy.run_module("ehs_runtime.batch", argv, "ehs batch")


if __name__ == "__main__":
    raise SystemExit(main())
