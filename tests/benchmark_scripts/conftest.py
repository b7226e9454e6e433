"""The analysis scripts under ``benchmarks/`` import each other as siblings (they are run as
scripts, with their folder on ``sys.path``): put that folder on the path for their tests."""

import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
if str(BENCHMARKS) not in sys.path:
    sys.path.insert(0, str(BENCHMARKS))
