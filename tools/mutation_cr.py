"""The part of `make mutation` that mutmut cannot do: cosmic-ray on decorated functions.

mutmut 3 mutates a function by routing its calls through a Python trampoline, so it leaves
decorated functions alone: the numba kernels (`vlctrl/control/kernels.py`, all ``@njit``) and
the registered trajectory factories (``@TRAJECTORIES.register``). cosmic-ray mutates the file
on disk instead, one mutant at a time, so a kernel mutant is what numba compiles (its cache,
keyed on the source file and kept in step by `vlctrl.jit`, is recompiled) and the
compiled-vs-numpy tests see it. Each target below is limited, by cosmic-ray's line filter, to
the bodies of its decorated functions, and to operators like mutmut's (one swap per operator,
numbers +-1), so that the two tools together cover each line once.

    python tools/mutation_cr.py [--out DIR] [--every K] [TARGET ...]

``--every K`` runs every K-th pending mutant (by job order after filtering, deterministic)
and records the others as skipped. Writes DIR/TARGET.toml, DIR/TARGET.sqlite and prints a
report per target: killed / total, timeouts, and each survivor with its line and operator.
Run it in a clean tree, after mutmut and with nothing else testing the tree: cosmic-ray edits
the file in place and restores it after each mutant (`git checkout` the file if it is stopped).
"""

from __future__ import annotations

import argparse
import ast
import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Operators like mutmut's: + <-> -, * <-> /, ** -> *, neighbouring comparisons, and/or,
# unary minus and not removed, numbers +-1, True <-> False, a loop run zero times.
EXCLUDED_OPERATORS = [
    "core/ReplaceBinaryOperator_(?!Add_Sub|Sub_Add|Mul_Div|Div_Mul|Pow_Mul|FloorDiv_Div|Mod_Div)",
    "core/ReplaceComparisonOperator_(?!Lt_LtE|LtE_Lt|Gt_GtE|GtE_Gt|Eq_NotEq|NotEq_Eq|Is_IsNot|IsNot_Is)",
    "core/ReplaceUnaryOperator_(?!Delete_USub|Delete_Not)",
    "core/ExceptionReplacer",
    "core/RemoveDecorator",
    "core/VariableReplacer",
    "core/VariableInserter",
    "core/ReplaceBreakWithContinue",
    "core/ReplaceContinueWithBreak",
    "core/AddNot",
]


@dataclass(frozen=True)
class Target:
    """A file, which of its decorated functions to mutate, and the tests that exercise them."""

    module: str
    decorator: str  # source text the decorator starts with
    tests: str  # pytest arguments
    timeout_s: float


PYTEST_FLAGS = "-m pytest -x -q -p no:cacheprovider -p no:randomly"
TARGETS = {
    # Every kernel is compiled; a mutant costs one compilation of the laws (10-40 s).
    "kernels": Target(
        "vlctrl/control/kernels.py",
        "numba.njit",
        "tests/test_compiled.py tests/test_law.py"
        " -k 'kernel_torques or (compiled_loop_runs_the_same and paper) or law'",
        900.0,
    ),
    "trajectories": Target(
        "vlctrl/references/trajectories.py",
        "TRAJECTORIES.register",
        "tests/test_trajectories.py",
        300.0,
    ),
}


def decorated_bodies(path: Path, decorator: str) -> list[str]:
    """Line ranges ("a-b") of the bodies of functions in ``path`` decorated by ``decorator``."""
    source = path.read_text()
    ranges = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.FunctionDef) and any(
            ast.get_source_segment(source, d, padded=False).startswith(decorator)  # type: ignore[union-attr]
            for d in node.decorator_list
        ):
            body = node.body
            first = body[1] if isinstance(body[0], ast.Expr) and len(body) > 1 else body[0]
            ranges.append(f"{first.lineno}-{node.end_lineno}")  # docstring left out
    return ranges


def write_config(name: str, target: Target, out: Path) -> Path:
    lines = decorated_bodies(ROOT / target.module, target.decorator)
    exclude = ",\n  ".join(json.dumps(e) for e in EXCLUDED_OPERATORS)
    command = json.dumps(f"{sys.executable} {PYTEST_FLAGS} {target.tests}")
    text = f"""[cosmic-ray]
module-path = "{target.module}"
timeout = {target.timeout_s}
excluded-modules = []
test-command = {command}

[cosmic-ray.distributor]
name = "local"

[cosmic-ray.filters.operators-filter]
exclude-operators = [
  {exclude},
]

[cosmic-ray.filters.line-filter.lines]
"{target.module}" = {json.dumps(lines)}
"""
    config = out / f"{name}.toml"
    config.write_text(text)
    return config


def sample(session: Path, every: int) -> None:
    """Keep every ``every``-th pending job (in job-id order) and mark the others skipped."""
    from cosmic_ray.work_db import use_db
    from cosmic_ray.work_item import WorkerOutcome, WorkResult

    with use_db(str(session)) as db:
        pending = sorted(item.job_id for item in db.pending_work_items)
        dropped = [job for i, job in enumerate(pending) if i % every]
        db.set_multiple_results(
            dropped, WorkResult(output="sampled out", worker_outcome=WorkerOutcome.SKIPPED)
        )


def report(session: Path, module: str) -> dict[str, object]:
    from cosmic_ray.work_db import use_db
    from cosmic_ray.work_item import TestOutcome, WorkerOutcome

    source = (ROOT / module).read_text().splitlines()
    killed = survived = timeouts = 0
    survivors = []
    with use_db(str(session)) as db:
        for item, result in db.completed_work_items:
            if result.worker_outcome == WorkerOutcome.SKIPPED:
                continue
            mutation = item.mutations[0]
            if result.worker_outcome == WorkerOutcome.ABNORMAL:
                timeouts += 1
            elif result.test_outcome == TestOutcome.SURVIVED:
                survived += 1
                line = mutation.start_pos[0]
                survivors.append(
                    {
                        "line": line,
                        "operator": mutation.operator_name,
                        "occurrence": mutation.occurrence,
                        "code": source[line - 1].strip(),
                        "job": item.job_id,
                    }
                )
            else:
                killed += 1
    return {
        "module": module,
        "killed": killed,
        "timeouts": timeouts,
        "survived": survived,
        "total": killed + timeouts + survived,
        "survivors": sorted(survivors, key=lambda s: (s["line"], s["operator"])),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("targets", nargs="*", default=list(TARGETS), choices=list(TARGETS))
    parser.add_argument("--out", type=Path, default=ROOT / "mutants" / "cosmic-ray")
    parser.add_argument("--every", type=int, default=1, help="run every K-th mutant")
    parser.add_argument("--report-only", action="store_true")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    bin_dir = Path(sys.executable).parent
    for name in args.targets:
        target = TARGETS[name]
        config = write_config(name, target, args.out)
        session = args.out / f"{name}.sqlite"
        if not args.report_only:
            session.unlink(missing_ok=True)
            run = [str(bin_dir / "cosmic-ray"), "init", str(config), str(session)]
            subprocess.run(run, check=True, cwd=ROOT)
            for tool in ("cr-filter-operators", "cr-filter-lines"):
                arguments = [str(session), str(config)]
                if tool == "cr-filter-lines":
                    arguments = ["--config", str(config), str(session)]
                subprocess.run([str(bin_dir / tool), *arguments], check=True, cwd=ROOT)
            baseline = [str(bin_dir / "cosmic-ray"), "baseline", str(config)]
            subprocess.run(baseline, check=True, cwd=ROOT)  # the tests pass on the real code
            if args.every > 1:
                sample(session, args.every)
            started = time.monotonic()
            execute = [str(bin_dir / "cosmic-ray"), "exec", str(config), str(session)]
            subprocess.run(execute, check=True, cwd=ROOT)
            print(f"{name}: {time.monotonic() - started:.0f} s")
        summary = report(session, target.module)
        (args.out / f"{name}.json").write_text(json.dumps(summary, indent=2) + "\n")
        print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
