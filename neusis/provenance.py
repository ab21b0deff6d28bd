"""Where a measured figure comes from: date, machine, code version and the exact command, as a results-file header."""

from __future__ import annotations

import datetime as _dt
import os
import platform
import shlex
import subprocess
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Provenance:
    """The facts a results file states about the run that wrote it."""

    date: str
    cpu: str
    cpu_features: str
    cores: int
    memory_gib: float
    system: str
    python: str
    commit: str
    command: str

    def markdown(self) -> str:
        """The facts as a short markdown block (for the top of a results file)."""
        return (f"- date: {self.date}\n- machine: {self.cores} cores ({self.cpu}; {self.cpu_features}), {self.memory_gib:.0f} GiB, "
                f"{self.system}, Python {self.python}\n- code: {self.commit}\n- command: `{self.command}`\n")


def _proc_field(path: str, key: str) -> str | None:
    """The value after `key:` on the first line of a /proc file that starts with `key`; None where absent."""
    try:
        for line in Path(path).read_text().splitlines():
            if line.startswith(key):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def _cpu_model() -> str:
    return _proc_field("/proc/cpuinfo", "model name") or platform.processor() or platform.machine()


#: The vector extensions that decide how fast the networks run: int8 CarNet is twice as fast as float with VNNI
#: and no faster with AVX2 alone (benchmarks/results/carnet-runtime-2026-12-22.md), so a figure names them.
SPEED_FLAGS = ("avx2", "fma", "avx512f", "avx512_vnni", "avx_vnni", "amx_int8")


def _cpu_features() -> str:
    """Which of `SPEED_FLAGS` the CPU has, as listed in /proc/cpuinfo ("unknown" where it cannot be read)."""
    flags = _proc_field("/proc/cpuinfo", "flags")
    if flags is None:
        return "unknown CPU features"
    have = set(flags.split())
    return " ".join(f for f in SPEED_FLAGS if f in have) or "none of " + " ".join(SPEED_FLAGS)


def _memory_gib() -> float:
    kib = _proc_field("/proc/meminfo", "MemTotal")  # "24576000 kB"
    return int(kib.split()[0]) / 2**20 if kib else float("nan")


def _commit(repo: Path) -> str:
    """`git describe`-like: the commit, and "+ uncommitted changes" when the tree is dirty; "unknown" outside git."""
    try:
        head = subprocess.run(["git", "-C", str(repo), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown (not a git checkout)"
    return f"{head} + uncommitted changes" if dirty else head


def _command(argv: Sequence[str]) -> str:
    """The command as a user types it in the repository: the interpreter as `.venv/bin/python` when it is ours."""
    exe = Path(sys.executable)
    python = ".venv/bin/python" if exe.parent.parent.name == ".venv" else exe.name
    first = Path(argv[0]) if argv else Path("?")
    if first.name == "neusis" or (first.parent.name == "neusis" and first.name in ("__main__.py", "cli.py")):
        return shlex.join([".venv/bin/neusis", *argv[1:]])
    if first.name == "__main__.py":  # python -m PACKAGE
        return shlex.join([python, "-m", first.parent.name, *argv[1:]])
    try:
        first = first.resolve().relative_to(Path.cwd())
    except ValueError:
        pass
    return shlex.join([python, str(first), *argv[1:]])


def collect(argv: Sequence[str] | None = None) -> Provenance:
    """The provenance of the running command (`argv` defaults to `sys.argv`)."""
    args = list(sys.argv if argv is None else argv)
    return Provenance(
        date=_dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        cpu=_cpu_model(), cpu_features=_cpu_features(), cores=len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 0,
        memory_gib=_memory_gib(), system=f"{platform.system()} {platform.release()}",
        python=platform.python_version(), commit=_commit(Path(__file__).resolve().parent.parent),
        command=_command(args))


def write_result(path: Path, text: str, title: str | None = None, argv: Sequence[str] | None = None) -> Path:
    """Write a results file: an optional `# title`, the provenance block, then `text` in a code block
    (what the command printed); the parent folder is created."""
    path.parent.mkdir(parents=True, exist_ok=True)
    head = f"# {title}\n\n" if title else ""
    path.write_text(f"{head}{collect(argv).markdown()}\n```\n{text.rstrip()}\n```\n")
    return path


class _Tee:
    """A text stream that writes to the real stdout and remembers what it wrote."""

    def __init__(self, out) -> None:  # noqa: ANN001 - any text stream
        self.out, self.parts = out, []

    def write(self, s: str) -> int:
        self.parts.append(s)
        return self.out.write(s)

    def flush(self) -> None:
        self.out.flush()


@contextmanager
def recorded(path: Path | None, title: str | None = None) -> Iterator[None]:
    """Print as usual; when `path` is given, also write what was printed as a results file (`write_result`),
    even when the block fails part-way (what was measured so far is kept)."""
    if path is None:
        yield
        return
    tee, real = _Tee(sys.stdout), sys.stdout
    sys.stdout = tee  # type: ignore[assignment]
    try:
        yield
    finally:
        sys.stdout = real
        write_result(path, "".join(tee.parts), title)
        print(f"results written to {path}")
