"""``python -m nimscore.evidence``: the same as ``nimscore evidence``."""

from __future__ import annotations

import sys

from ..cli import main

if __name__ == "__main__":  # importing the module (as tests/test_plot.py does) runs nothing
    sys.exit(main(["evidence", *sys.argv[1:]]))
