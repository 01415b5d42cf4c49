"""A small mutation-testing runner: listed one-line mutations, each run against its tests.

Usage (from the repository root; the machine is shared, so nice it and run it in chunks)::

    nice -n 10 uv run python tools/mutate.py               # all of tools/mutations.toml
    nice -n 10 uv run python tools/mutate.py --only tipi   # files whose path has "tipi"
    nice -n 10 uv run python tools/mutate.py --only model-27,travel-72   # these two ids
    nice -n 10 uv run python tools/mutate.py --chunk 2/4   # the second quarter of the list
    uv run python tools/mutate.py --list                   # print the list, run nothing

Each entry of ``tools/mutations.toml`` names the file, the original line text (it must match
exactly one line of the file, leading and trailing blanks ignored), its replacement and the
tests that should kill it. The runner copies the working tree (tracked and untracked,
not-ignored files) into a scratch directory once, with ``../shared`` linked beside it as the
tests expect, and never writes to the working tree. For each mutation it edits the scratch copy,
runs ``pytest -x`` on the listed tests there, and restores the file bit for bit with its
original modification time.

Why not mutmut or cosmic-ray: both mutate every operator of a module and rerun the tests per
mutant, which for numba kernels means a recompilation of every kernel that calls the mutant
(tens of seconds each, hundreds of mutants per module), and neither knows that a numba cache
entry of a caller holds its own copy of the callee (``sim.kernels.SelfContainedLibrary``): a
warm cache would run the unmutated copy and report a false survivor. Here every mutation is
chosen by hand to be meaningful, and the numba cache is handled explicitly: the unmutated tests
first warm a baseline cache; each mutation starts from a copy of that baseline with the entries
of the mutated module and of every module that imports it (transitively) removed, so whatever
uses the mutant recompiles it and nothing else does.

A mutation is *killed* when its tests fail (or time out), *survived* when they pass. An entry
with ``equivalent = "reason"`` is a mutation known not to change behaviour (the reason says
why); it is still run, and reported as *equivalent* when it survives. The exit status is 1 when
a mutation without such a reason survives, or when the unmutated tests fail.
"""

from __future__ import annotations

import argparse
import ast
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
MUTATIONS_FILE = REPO_ROOT / "tools" / "mutations.toml"
TIMEOUT_FACTOR = 5.0
"""A mutant's tests may take this many times the unmutated run (plus compile time) before they
count as killed by time-out (a mutant that loops forever)."""
TIMEOUT_EXTRA_S = 180.0
"""Added to every time-out: the recompilation of the kernels that use the mutant."""


@dataclass(frozen=True)
class Mutation:
    """One listed one-line change of one file and the tests that should notice it."""

    id: str
    file: str
    original: str
    replacement: str
    tests: tuple[str, ...]
    equivalent: str | None = None


@dataclass(frozen=True)
class Outcome:
    """What the tests made of one mutation."""

    mutation: Mutation
    killed: bool
    seconds: float
    detail: str


def load_mutations(path: Path = MUTATIONS_FILE) -> list[Mutation]:
    """The mutations of ``path``: a ``[files."PATH"]`` table gives a file's default tests, each
    ``[[mutation]]`` its file, original, replacement and optionally tests and equivalent."""
    data = tomllib.loads(path.read_text())
    defaults = {name: tuple(table["tests"]) for name, table in data.get("files", {}).items()}
    mutations = []
    for number, entry in enumerate(data["mutation"], start=1):
        file = entry["file"]
        tests = tuple(entry.get("tests", defaults.get(file, ())))
        if not tests:
            raise SystemExit(f"mutation {number} ({file}): no tests listed")
        mutations.append(
            Mutation(
                id=entry.get("id", f"{Path(file).stem}-{number}"),
                file=file,
                original=entry["original"],
                replacement=entry["replacement"],
                tests=tests,
                equivalent=entry.get("equivalent"),
            )
        )
    return mutations


def mutated_text(text: str, mutation: Mutation) -> str:
    """``text`` with the one line whose stripped content is ``mutation.original`` replaced,
    keeping that line's indentation; an error when no line or several lines match."""
    lines = text.splitlines(keepends=True)
    matches = [i for i, line in enumerate(lines) if line.strip() == mutation.original.strip()]
    if len(matches) != 1:
        raise ValueError(
            f"{mutation.id}: {len(matches)} lines of {mutation.file} read {mutation.original!r}"
        )
    line = lines[matches[0]]
    indent = line[: len(line) - len(line.lstrip())]
    ending = line[len(line.rstrip("\r\n")) :]
    lines[matches[0]] = indent + mutation.replacement.strip() + ending
    return "".join(lines)


def check_mutations(mutations: list[Mutation], root: Path = REPO_ROOT) -> None:
    """Every mutation applies to the current sources and still parses."""
    for mutation in mutations:
        text = mutated_text((root / mutation.file).read_text(), mutation)
        ast.parse(text, filename=mutation.file)


def copy_tree(source: Path, target: Path) -> None:
    """Copy the working tree's tracked and untracked, not-ignored files into ``target``."""
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=source,
        check=True,
        capture_output=True,
    ).stdout.split(b"\0")
    for raw in listed:
        if not raw:
            continue
        relative = Path(os.fsdecode(raw))
        origin = source / relative
        if not origin.is_file():
            continue  # deleted in the working tree but still tracked
        destination = target / relative
        destination.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(origin, destination)


def module_name(relative: Path) -> str:
    parts = list(relative.with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def import_graph(root: Path) -> dict[str, set[str]]:
    """For each module of the repository, the repository modules it imports."""
    modules = {
        module_name(path.relative_to(root)): path
        for path in root.rglob("*.py")
        if ".venv" not in path.parts
    }
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        imported: set[str] = set()
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                imported.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*anchor, base] if base else anchor)
                imported.add(base)
                imported.update(f"{base}.{alias.name}" for alias in node.names)
        graph[name] = {module for module in imported if module in modules}
    return graph


def dependents(graph: dict[str, set[str]], module: str) -> set[str]:
    """``module`` and every module that imports it, directly or through others."""
    found = {module}
    changed = True
    while changed:
        changed = False
        for name, imported in graph.items():
            if name not in found and imported & found:
                found.add(name)
                changed = True
    return found


def drop_cache_entries(cache_dir: Path, root: Path, modules: set[str]) -> None:
    """Remove the numba cache files (index and data) of the kernels defined in ``modules``."""
    for module in modules:
        relative = Path(*module.split("."))
        source = root / relative.with_suffix(".py")
        if not source.exists():
            source = root / relative / "__init__.py"
        # numba's user-provided cache locator mirrors the source's absolute directory.
        directory = cache_dir / source.parent.relative_to(source.parent.anchor)
        for entry in directory.glob(f"{source.stem}.*"):
            if entry.suffix in {".nbi", ".nbc"}:
                entry.unlink()


def run_tests(
    scratch: Path, tests: tuple[str, ...], cache_dir: Path, timeout_s: float
) -> tuple[bool, float, str]:
    """Run pytest on ``tests`` in the scratch copy; (passed, seconds, last lines of output)."""
    environment = dict(os.environ)
    environment["NUMBA_CACHE_DIR"] = str(cache_dir)
    environment["PYTHONPATH"] = str(scratch)
    environment["PYTHONDONTWRITEBYTECODE"] = "1"
    command = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests]
    started = time.monotonic()
    try:
        result = subprocess.run(
            command,
            cwd=scratch,
            env=environment,
            capture_output=True,
            text=True,
            timeout=timeout_s,
        )
    except subprocess.TimeoutExpired:
        return False, time.monotonic() - started, f"timed out after {timeout_s:.0f} s"
    output = (result.stdout + result.stderr).strip().splitlines()
    summary = next((line for line in reversed(output) if " in " in line), "")
    failed = next((line for line in output if line.startswith(("FAILED", "ERROR"))), "")
    return result.returncode == 0, time.monotonic() - started, failed or summary


def run_mutations(mutations: list[Mutation], keep: bool = False) -> list[Outcome]:
    """Run every mutation in one scratch copy; print each outcome as it comes."""
    workspace = Path(tempfile.mkdtemp(prefix="voxplore-mutate-"))
    scratch = workspace / REPO_ROOT.name
    shared = REPO_ROOT.parent / "shared"
    if shared.is_dir():
        (workspace / "shared").symlink_to(shared)
    copy_tree(REPO_ROOT, scratch)
    baseline_cache = workspace / "numba-baseline"
    cache_dir = workspace / "numba-mutant"
    graph = import_graph(scratch)
    outcomes = []
    try:
        suites = sorted({test for mutation in mutations for test in mutation.tests})
        print(f"scratch copy: {scratch}", flush=True)
        passed, baseline_s, detail = run_tests(scratch, tuple(suites), baseline_cache, 3600)
        print(f"unmutated tests: {'pass' if passed else 'FAIL'} in {baseline_s:.0f} s", flush=True)
        if not passed:
            raise SystemExit(f"the unmutated tests fail, mutations mean nothing: {detail}")
        for mutation in mutations:
            outcome = run_one(mutation, scratch, graph, baseline_cache, cache_dir, baseline_s)
            outcomes.append(outcome)
            print(format_outcome(outcome), flush=True)
    finally:
        if keep:
            print(f"kept {workspace}")
        else:
            shutil.rmtree(workspace, ignore_errors=True)
    return outcomes


def run_one(
    mutation: Mutation,
    scratch: Path,
    graph: dict[str, set[str]],
    baseline_cache: Path,
    cache_dir: Path,
    baseline_s: float,
) -> Outcome:
    """Apply one mutation in the scratch copy, run its tests, restore the file exactly."""
    path = scratch / mutation.file
    original = path.read_bytes()
    stat = path.stat()
    shutil.rmtree(cache_dir, ignore_errors=True)
    if baseline_cache.is_dir():
        shutil.copytree(baseline_cache, cache_dir)
    drop_cache_entries(cache_dir, scratch, dependents(graph, module_name(Path(mutation.file))))
    try:
        path.write_text(mutated_text(original.decode(), mutation))
        # A modification time of its own, so that no cache entry can match the mutant.
        later_ns = stat.st_mtime_ns + 1_000_000_000
        os.utime(path, ns=(later_ns, later_ns))
        timeout_s = TIMEOUT_FACTOR * baseline_s + TIMEOUT_EXTRA_S
        passed, seconds, detail = run_tests(scratch, mutation.tests, cache_dir, timeout_s)
    finally:
        path.write_bytes(original)
        os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    return Outcome(mutation, killed=not passed, seconds=seconds, detail=detail)


def format_outcome(outcome: Outcome) -> str:
    mutation = outcome.mutation
    if outcome.killed:
        verdict = "killed"
    elif mutation.equivalent:
        verdict = "equivalent"
    else:
        verdict = "SURVIVED"
    change = f"{mutation.original.strip()!r} -> {mutation.replacement.strip()!r}"
    return (
        f"{verdict:10s} {mutation.id:28s} {mutation.file}: {change} "
        f"({outcome.seconds:.0f} s; {outcome.detail})"
    )


def selected(mutations: list[Mutation], only: str | None, chunk: str | None) -> list[Mutation]:
    if only:
        wanted = [part for part in only.split(",") if part]
        mutations = [m for m in mutations if any(w in m.file or w == m.id for w in wanted)]
    if chunk:
        index, count = (int(part) for part in chunk.split("/"))
        if not 1 <= index <= count:
            raise SystemExit(f"--chunk {chunk}: want I/N with 1 <= I <= N")
        size = -(-len(mutations) // count)
        mutations = mutations[(index - 1) * size : index * size]
    return mutations


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--only", help="comma-separated: mutations whose file contains one, or whose id is one"
    )
    parser.add_argument("--chunk", help="I/N: run the I-th of N equal parts of the list")
    parser.add_argument("--list", action="store_true", help="print the mutations, run nothing")
    parser.add_argument("--keep", action="store_true", help="keep the scratch directory")
    args = parser.parse_args(argv)
    # A terminated run still removes its scratch copy (the `finally` of `run_mutations`).
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    mutations = selected(load_mutations(), args.only, args.chunk)
    check_mutations(mutations)
    if args.list:
        for mutation in mutations:
            tests = " ".join(mutation.tests)
            print(
                f"{mutation.id:28s} {mutation.file}: {mutation.original.strip()!r} -> "
                f"{mutation.replacement.strip()!r}  [{tests}]"
            )
        return 0
    outcomes = run_mutations(mutations, keep=args.keep)
    survivors = [o for o in outcomes if not o.killed and not o.mutation.equivalent]
    equivalent = [o for o in outcomes if not o.killed and o.mutation.equivalent]
    killed = sum(o.killed for o in outcomes)
    print(
        f"\n{killed} killed, {len(equivalent)} equivalent survivors, "
        f"{len(survivors)} non-equivalent survivors of {len(outcomes)} mutations"
    )
    for outcome in survivors:
        print("  survivor:", format_outcome(outcome))
    return 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main())
