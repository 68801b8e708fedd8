"""``python -m nimscore.evidence``: the same as ``nimscore evidence``."""

from __future__ import annotations

import sys

from ..cli import main

sys.exit(main(["evidence", *sys.argv[1:]]))
