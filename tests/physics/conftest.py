"""Make the independent reference solutions in ``_references.py`` importable as ``_references``
(works from the repository root, with or without pytest-xdist)."""

import sys
from pathlib import Path

_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)
