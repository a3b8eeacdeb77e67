"""``python -m harness.benchmark [N]``: benchmark v2 with N cases (default 24) from seed 0."""
import sys

from .runner import run_benchmark

run_benchmark(int(sys.argv[1]) if len(sys.argv) > 1 else 24, 0)
