"""Every K-th mutmut mutant of each module, by name: the deterministic sample `make mutation` runs.

    python tools/mutation_sample.py K > names.txt

Generates the mutants into mutants/ as `mutmut run` does first (mutmut 3.10 has no command
for that step alone), reads the mutant functions it wrote and prints the names of the 0th,
K-th, 2K-th, ... of each module, in mutmut's names sorted by function and number.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MUTANT = re.compile(r"^\s*def (x\S*?__mutmut_\d+)\(", re.MULTILINE)


def names(every: int) -> list[str]:
    chosen = []
    for path in sorted((ROOT / "mutants" / "vlctrl").rglob("*.py")):
        module = ".".join(path.relative_to(ROOT / "mutants").with_suffix("").parts)
        found = sorted(set(MUTANT.findall(path.read_text())), key=_natural)
        chosen += [f"{module}.{name}" for name in found[::every]]
    return chosen


def _natural(name: str) -> tuple[str, int]:
    stem, number = name.rsplit("__mutmut_", 1)
    return stem, int(number)


def generate() -> None:
    """mutmut 3.10's `_run` up to the mutants (`mutmut.__main__`), without running tests."""
    import contextlib
    import os

    from mutmut import __main__ as mutmut_main

    os.chdir(ROOT)
    mutmut_main.set_mutant_under_test("mutant_generation")
    mutmut_main.config()
    os.makedirs(mutmut_main.get_mutants_dir(), exist_ok=True)
    with contextlib.redirect_stdout(sys.stderr):
        mutmut_main.copy_src_dir()
        mutmut_main.copy_also_copy_files()
        mutmut_main.setup_source_paths()
        mutmut_main.store_lines_covered_by_tests()
        mutmut_main.create_mutants(os.cpu_count() or 2)


if __name__ == "__main__":
    generate()
    print("\n".join(names(int(sys.argv[1]) if len(sys.argv) > 1 else 1)))
