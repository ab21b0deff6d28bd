"""What the sandbox worker gives up once its tools are loaded: writing files, sockets, new programs and processes.

Two layers, each applied where the kernel and the installed packages allow, and reported as a
`Confinement` (the worker sends it to the parent; `Sandbox.confinement` shows it):
- seccomp (`pyseccomp`, over Debian's libseccomp2), for every thread of the worker: opening a file
  for writing or creating it, removing, renaming or linking files, changing their modes, new sockets
  (connect, bind, listen, accept), execve, fork and clone of a process (threads stay allowed), io_uring,
  ptrace, signals to other processes, raising resource limits, and kernel-wide operations (mount,
  modules, keys, BPF) fail with EPERM (ENOSYS for clone3, so that threads fall back to clone).
- Landlock (`landlock`), for the thread that runs programs: every file-system write right is denied
  beneath `/`. Reading stays allowed (the worker reads its frames from a mapped file).
The connection to the parent is an already-open socket; reading and writing it is unaffected.
"""

from __future__ import annotations

import errno
import os
from dataclasses import dataclass
from typing import Any

#: Syscalls denied outright (EPERM): files, sockets, processes, debugging, the kernel.
DENIED_SYSCALLS = (
    "creat", "unlink", "unlinkat", "rename", "renameat", "renameat2", "mkdir", "mkdirat", "rmdir", "link", "linkat",
    "symlink", "symlinkat", "chmod", "fchmod", "fchmodat", "chown", "fchown", "lchown", "fchownat", "truncate",
    "ftruncate", "fallocate",
    "mknod", "mknodat", "utime", "utimes", "utimensat", "futimesat", "setxattr", "lsetxattr", "fsetxattr",
    "removexattr", "lremovexattr", "fremovexattr", "socket", "socketpair", "connect", "bind", "listen", "accept",
    "accept4", "execve", "execveat", "fork", "vfork", "ptrace", "process_vm_readv", "process_vm_writev",
    "io_uring_setup", "io_uring_enter", "io_uring_register", "setrlimit", "tkill", "mount", "umount2", "chroot",
    "pivot_root", "unshare", "setns", "bpf", "perf_event_open", "keyctl", "add_key", "request_key", "init_module",
    "finit_module", "delete_module", "kexec_load", "reboot", "swapon", "swapoff", "openat2", "name_to_handle_at",
    "open_by_handle_at",
)
#: Syscalls that answer ENOSYS, so that libc falls back to one the filter can inspect.
UNAVAILABLE_SYSCALLS = ("clone3",)
#: open/openat flags that make an open a write (each denied with EPERM).
_WRITE_FLAGS = (os.O_WRONLY, os.O_RDWR, os.O_CREAT, os.O_TRUNC, os.O_APPEND)
_CLONE_THREAD = 0x00010000


@dataclass(frozen=True)
class Confinement:
    """Which OS-level restrictions the worker put on itself, and why any is missing."""

    seccomp: bool = False
    landlock: bool = False
    notes: tuple[str, ...] = ()

    def describe(self) -> str:
        on = [n for n, v in (("seccomp", self.seccomp), ("landlock", self.landlock)) if v]
        return (", ".join(on) or "none") + "".join(f"; {n}" for n in self.notes)


def _import_seccomp() -> Any:
    """The pyseccomp module, or why it cannot be had (it loads libseccomp at import, looking in temporary files)."""
    try:
        import pyseccomp
    except (ImportError, RuntimeError, OSError) as exc:  # pyseccomp raises RuntimeError without libseccomp
        return f"seccomp unavailable ({type(exc).__name__}: {exc})"
    return pyseccomp


def _seccomp(sc: Any) -> str | None:
    """Install the seccomp filter on every thread; None, or why it could not be."""
    if isinstance(sc, str):
        return sc
    try:
        f = sc.SyscallFilter(sc.ALLOW)
        f.set_attr(sc.Attr.CTL_TSYNC, 1)
        eperm = sc.ERRNO(errno.EPERM)
        for name in DENIED_SYSCALLS:
            try:
                f.add_rule(eperm, name)
            except (OSError, ValueError, RuntimeError):
                pass  # a syscall this architecture does not have
        for name in UNAVAILABLE_SYSCALLS:
            try:
                f.add_rule(sc.ERRNO(errno.ENOSYS), name)
            except (OSError, ValueError, RuntimeError):
                pass
        for flag in _WRITE_FLAGS:
            f.add_rule(eperm, "open", sc.Arg(1, sc.MASKED_EQ, flag, flag))
            f.add_rule(eperm, "openat", sc.Arg(2, sc.MASKED_EQ, flag, flag))
        f.add_rule(eperm, "clone", sc.Arg(0, sc.MASKED_EQ, _CLONE_THREAD, 0))  # a process, not a thread
        pid = os.getpid()
        f.add_rule(eperm, "kill", sc.Arg(0, sc.NE, pid))
        f.add_rule(eperm, "tgkill", sc.Arg(0, sc.NE, pid))
        f.add_rule(eperm, "prlimit64", sc.Arg(2, sc.NE, 0))  # setting a limit (getting one passes NULL)
        f.load()
    except (OSError, ValueError, RuntimeError, AttributeError) as exc:
        return f"seccomp not applied ({type(exc).__name__}: {exc})"
    return None


def _landlock() -> str | None:
    """Deny every file-system write right to this thread; None, or why it could not be."""
    try:
        import landlock
    except ImportError as exc:
        return f"landlock unavailable ({exc})"
    try:
        a = landlock.FSAccess
        writes = a.all() & ~(a.READ_FILE | a.READ_DIR)
        landlock.Ruleset(restrict_rules=writes).apply()
    except (OSError, landlock.LandlockError, AttributeError, ValueError) as exc:
        return f"landlock not applied ({type(exc).__name__}: {exc})"
    return None


def confine(enabled: bool = True) -> Confinement:
    """Apply Landlock, then seccomp, to this process; what holds (nothing when `enabled` is False)."""
    if not enabled:
        return Confinement(notes=("turned off (SandboxConfig.confine)",))
    module = _import_seccomp()  # before Landlock: finding libseccomp writes a temporary file
    ll = _landlock()  # before seccomp: its syscalls and prctl must not be filtered
    sc = _seccomp(module)
    return Confinement(seccomp=sc is None, landlock=ll is None, notes=tuple(n for n in (ll, sc) if n))
