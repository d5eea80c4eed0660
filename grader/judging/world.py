"""The world the student process runs in: built by whitelist, gone when the exercise ends.

The student process (:mod:`grader.judging.student`) calls :func:`enter` before it runs a line of the
submission, in the warm fork and in a fresh interpreter alike. It takes new mount, network, IPC,
UTS and PID namespaces (and, for an ordinary user, a user namespace that maps only its own uid)
and a new root on a tmpfs that holds, read-only, only

* the C and Python runtime (``/usr``, the ``/lib*`` and ``/bin`` links, ``sys.base_prefix``) and the
  virtual environment (``sys.prefix``), each at its own path;
* a project directory (:data:`PROJECT`, on ``PYTHONPATH``) with ``course/`` and the few modules of
  the grader the student process itself imports (:data:`STUDENT_MODULES`: the wire format, the
  capped print, the probe networks the judge sends); nothing of ``solutions/``, the suites,
  ``tests/`` or ``.git``, nor any other file of the machine;

and private, size-limited tmpfs on ``/tmp``, ``/dev/shm``, ``/var/tmp``, the home and the working
directory, a ``/proc`` of its own PID namespace (torch reads ``/proc/cpuinfo``), and a ``/dev`` of
``null``, ``zero``, ``random`` and ``urandom``. The network namespace has only a loopback that is down:
no address, the host's own included, is reachable. The process that called :func:`enter` stays
outside the new PID namespace and waits: its child is the namespace's pid 1, which runs the
submission; when pid 1 ends, the kernel kills every process left in the namespace.

Last, once the world and the resource limits are in place and before a line of the submission runs,
the student process installs a seccomp filter (:func:`refuse_unbounded_memory`, called by
:mod:`grader.judging.sandbox`; inherited by every process it starts, and never removed) under which
these system calls fail with EPERM. Each of the first five makes memory that RLIMIT_AS does not see,
which without a cgroup (an ordinary user; root where cgroups are not delegable) nothing else bounds:

* ``memfd_create``: an anonymous file whose pages, written with ``write()``, are mapped nowhere
  (bounded only by RLIMIT_NOFILE x RLIMIT_FSIZE);
* ``memfd_secret``: the same hole (the pages stay in the file after ``munmap``), and they can never
  be swapped out;
* ``shmget``: a System V segment keeps its pages after ``shmdt`` has freed the address space (the
  new IPC namespace has the kernel's default ``shmall``: no bound but the machine's memory);
* ``msgget``: System V message queues, kernel memory (``msgmni`` x ``msgmnb``, about 500 MB);
* ``semget``: System V semaphore sets, kernel memory (400 sets of 32000 took 742 MiB here, and
  32000 sets are allowed);
* ``userfaultfd``: not memory, but it lets a process stop the kernel at a page fault of its
  choosing, the usual way to widen a race in kernel code;

and so does every system call of another ABI than the native one (i386's ``int 0x80``, which has
numbers of its own for all of these). Nothing the course runs needs them: Python's and torch's shared
memory are files in ``/dev/shm`` (a tmpfs of :data:`TMPFS_MIB`), and multiprocessing's pipes and
sockets are untouched. The filter comes from libseccomp (Debian's ``libseccomp2``, through the
``pyseccomp`` binding, loaded when this module is imported); where it cannot be loaded or the kernel
refuses the filter, there is no world (:func:`available` says why). As root, the new IPC namespace
also allows no System V segment, queue or semaphore set at all (:data:`IPC_SYSCTLS`, where
``/proc/sys`` is writable): a second bound behind the filter.

:class:`Cgroup` is the judge's side: one cgroup per student process where the machine gives one
(root; cgroup v2, or v1's memory and pids controllers beside v2's unified hierarchy), under the
judge's own cgroup: memory of every process (shared memory and memfd included) bounded as a whole,
the number of processes bounded, CPU time of everything started read from ``cpu.stat``, and
everything killed at once with ``cgroup.kill``.
"""

from __future__ import annotations

import ctypes
import errno
import os
import socket
import sys
import time
from pathlib import Path

try:  # it dlopens libseccomp.so.2: here, in the judge (the student process inherits it), long before any new root
    import pyseccomp as _pyseccomp

    _SECCOMP_ERROR = ""
except (ImportError, OSError, RuntimeError) as _exc:  # pyseccomp raises RuntimeError where libseccomp is missing
    _pyseccomp, _SECCOMP_ERROR = None, f"{type(_exc).__name__}: {_exc}"

CLONE_NEWNS, CLONE_NEWUTS, CLONE_NEWIPC, CLONE_NEWUSER, CLONE_NEWPID, CLONE_NEWNET = (
    0x00020000, 0x04000000, 0x08000000, 0x10000000, 0x20000000, 0x40000000)
MS_RDONLY, MS_NOSUID, MS_NODEV, MS_NOEXEC, MS_REMOUNT, MS_BIND, MS_REC, MS_PRIVATE = (
    1, 2, 4, 8, 32, 4096, 1 << 14, 1 << 18)
MNT_DETACH = 2
PR_SET_PDEATHSIG, PR_GET_DUMPABLE, PR_SET_DUMPABLE = 1, 3, 4
SYS_PIVOT_ROOT = 155  # x86_64
_LOCKED_FLAGS = {os.ST_NOSUID: MS_NOSUID, os.ST_NODEV: MS_NODEV, os.ST_NOEXEC: MS_NOEXEC}

PROJECT = "/course-release"  # the project directory inside the world
HOME, WORKDIR = "/home/student", "/exercise"
TMPFS_MIB = 64  # each writable tmpfs
STUDENT_MODULES = ("grader", "grader.judging", "grader.judging.student", "grader.judging.sandbox",
                   "grader.judging.world", "grader.judging.spawn", "grader.judging.wire", "grader.judging.effects",
                   "grader.judging.printed", "grader.testnets",
                   "grader.checks")  # the probe networks (grader.testnets) the judge sends need grader.checks
INNER_UID = 1000  # the student's uid inside its user namespace (ordinary user)
# What the seccomp filter makes fail with EPERM (the module docstring says why each)
REFUSED_SYSCALLS = ("memfd_create", "memfd_secret", "shmget", "msgget", "semget", "userfaultfd")
# System V IPC of the student's own IPC namespace, where this process may set it (root): none at all
IPC_SYSCTLS = {"shmmax": "0", "shmall": "0", "shmmni": "0", "msgmni": "0", "sem": "0 0 0 0"}

_libc = ctypes.CDLL(None, use_errno=True)
_libc.mount.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_ulong, ctypes.c_char_p]


class WorldError(OSError):
    pass


def _check(rc: int, what: str) -> None:
    if rc != 0:
        e = ctypes.get_errno()
        raise WorldError(e, f"{what}: {os.strerror(e)}")


def _mount(src: str | None, dst: str, fstype: str | None, flags: int, data: str | None = None) -> None:
    _check(_libc.mount(src.encode() if src else None, dst.encode(), fstype.encode() if fstype else None,
                       flags, data.encode() if data else None), f"mount {src} on {dst}")


def _ro_bind(src: str, dst: str) -> None:
    """Bind ``src`` on ``dst`` read-only, keeping the flags the kernel locks (nosuid, nodev, noexec)."""
    _mount(src, dst, None, MS_BIND | MS_REC)
    locked = 0
    f = os.statvfs(src).f_flag
    for st, ms in _LOCKED_FLAGS.items():
        if f & st:
            locked |= ms
    _mount(None, dst, None, MS_REMOUNT | MS_BIND | MS_RDONLY | MS_NOSUID | MS_NODEV | locked)


def _seccomp():
    if _pyseccomp is None:
        raise WorldError(errno.ENOSYS, f"libseccomp could not be loaded ({_SECCOMP_ERROR})")
    return _pyseccomp


def refuse_unbounded_memory() -> None:
    """Install the seccomp filter (see the module docstring): each of :data:`REFUSED_SYSCALLS`, and every
    system call of another ABI than the native one (i386's ``int 0x80``), fails with EPERM, in this process,
    all its threads and everything it starts. It cannot be removed. Raises :class:`WorldError` where
    libseccomp or the kernel cannot install it."""
    sc = _seccomp()
    try:
        f = sc.SyscallFilter(sc.ALLOW)
        f.set_attr(sc.Attr.ACT_BADARCH, sc.ERRNO(errno.EPERM))
        f.set_attr(sc.Attr.CTL_TSYNC, 1)
        for name in REFUSED_SYSCALLS:
            nr = sc.resolve_syscall(sc.Arch.NATIVE, name)
            if nr < 0:
                raise WorldError(errno.ENOSYS, f"libseccomp does not know the system call {name}")
            f.add_rule(sc.ERRNO(errno.EPERM), nr)
        f.load()
    except WorldError:
        raise
    except OSError as exc:
        raise WorldError(exc.errno or errno.EINVAL, f"the seccomp filter could not be installed: {exc}") from None


def _write(path: str, text: str) -> None:
    with open(path, "w") as f:
        f.write(text)


def _close_sysv_ipc() -> None:
    """Right after the new IPC namespace is made: :data:`IPC_SYSCTLS` where they are writable (root with a
    writable ``/proc/sys``; not in a user namespace, where they are the host root's). A second bound behind the
    seccomp filter, which refuses the same calls for everyone."""
    for name, value in IPC_SYSCTLS.items():
        try:
            _write(f"/proc/sys/kernel/{name}", value)
        except OSError:
            return


def _project_files(repo: Path, course_files: list[str] | None = None) -> list[tuple[str, str]]:
    """(source, path under PROJECT) of what the student process may import from the checkout: the
    course modules of the notebook's release (``course_files``; all of course/ if None) and the
    grader's student side."""
    import importlib.util

    if course_files is None:
        out = [(str(repo / "course"), "course")]
    else:
        out = [(str(f), f"course/{Path(f).name}") for f in course_files]
    for name in STUDENT_MODULES:
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.origin and spec.origin.endswith(".py"):
            origin = Path(spec.origin).resolve()
            out.append((str(origin), str(origin.relative_to(repo.resolve()))))
    return out


def _runtime_paths() -> list[str]:
    out = []
    for p in dict.fromkeys(os.path.realpath(p) for p in (sys.base_prefix, sys.prefix)):
        if p != "/usr" and not p.startswith("/usr/"):
            out.append(p)
    return out


def enter(repo: Path, uid: int | None, course_files: list[str] | None = None) -> None:
    """Enter the world (see the module docstring). Returns in the namespace's pid 1, locked in:
    as root with ``uid``, running as ``uid``; otherwise as :data:`INNER_UID` of its own user
    namespace. The calling process never returns: it waits for pid 1 and exits as it did."""
    _seccomp()  # no world without its filter (installed by the caller as the last step of locking in)
    root = os.geteuid() == 0
    outer_uid, outer_gid = os.getuid(), os.getgid()
    files = _project_files(repo, course_files)
    flags = CLONE_NEWNS | CLONE_NEWNET | CLONE_NEWIPC | CLONE_NEWUTS | CLONE_NEWPID
    if not root:
        flags |= CLONE_NEWUSER
    _check(_libc.unshare(flags), "unshare")
    if root:
        _close_sysv_ipc()
    if not root:
        # /proc/self of a process that is not dumpable (the judge makes itself so) is root's: the maps
        # can be written only while this process is dumpable
        dumpable = _libc.prctl(PR_GET_DUMPABLE, 0, 0, 0, 0)
        _libc.prctl(PR_SET_DUMPABLE, 1, 0, 0, 0)
        _write("/proc/self/setgroups", "deny")
        _write("/proc/self/uid_map", f"{INNER_UID} {outer_uid} 1")
        _write("/proc/self/gid_map", f"{INNER_UID} {outer_gid} 1")
        _libc.prctl(PR_SET_DUMPABLE, dumpable if dumpable in (0, 1) else 0, 0, 0, 0)
    _mount(None, "/", None, MS_REC | MS_PRIVATE)
    # the new root's mount point, in this mount namespace only: a folder none of the sources lies under
    # (the tmpfs mounted there hides what it holds; a checkout under /tmp must stay visible)
    sources = [src for src, _ in files] + [sys.base_prefix, sys.prefix]
    new = next(d for d in ("/mnt", "/media", "/srv", "/opt", "/tmp") if os.path.isdir(d) and not any(
        os.path.realpath(p) == d or os.path.realpath(p).startswith(d + "/") for p in sources))
    _mount("tmpfs", new, "tmpfs", MS_NOSUID | MS_NODEV, "size=1m,mode=0755")
    binds = [("/usr", "/usr")] + [(p, p) for p in _runtime_paths()]
    for name in ("lib", "lib32", "lib64", "libx32", "bin", "sbin"):
        if os.path.islink("/" + name):
            os.symlink(os.readlink("/" + name), f"{new}/{name}")
        elif os.path.isdir("/" + name):
            binds.append(("/" + name, "/" + name))
    for src, dst in binds:
        os.makedirs(new + dst, exist_ok=True)
        _ro_bind(src, new + dst)
    os.makedirs(f"{new}/etc")
    if os.path.isfile("/etc/ld.so.cache"):
        open(f"{new}/etc/ld.so.cache", "w").close()
        _ro_bind("/etc/ld.so.cache", f"{new}/etc/ld.so.cache")
    for src, rel in files:
        dst = f"{new}{PROJECT}/{rel}"
        os.makedirs(os.path.dirname(dst), exist_ok=True)
        if os.path.isdir(src):
            os.makedirs(dst, exist_ok=True)
        else:
            open(dst, "w").close()
        _ro_bind(src, dst)
    os.makedirs(f"{new}/dev")
    for d in ("null", "zero", "random", "urandom"):
        open(f"{new}/dev/{d}", "w").close()
        _mount(f"/dev/{d}", f"{new}/dev/{d}", None, MS_BIND)
    for link, target in (("fd", "/proc/self/fd"), ("stdin", "/proc/self/fd/0"), ("stdout", "/proc/self/fd/1"),
                         ("stderr", "/proc/self/fd/2")):
        os.symlink(target, f"{new}/dev/{link}")
    for path, mode in (("/tmp", "1777"), ("/dev/shm", "1777"), ("/var/tmp", "1777"), (HOME, "0700"),
                       (WORKDIR, "0700")):
        os.makedirs(new + path, exist_ok=True)
        _mount("tmpfs", new + path, "tmpfs", MS_NOSUID | MS_NODEV, f"size={TMPFS_MIB}m,mode={mode}")
        if root and uid is not None:
            os.chown(new + path, uid, uid)
    os.makedirs(f"{new}/proc")
    os.makedirs(f"{new}/.old")

    child = os.fork()  # pid 1 of the new PID namespace
    if child:
        _wait_as(child)
    _libc.prctl(PR_SET_PDEATHSIG, 9, 0, 0, 0)  # pid 1 dies with the process outside, and the namespace with it
    # A new /proc while the old root (with its whole /proc) is still attached: in a user namespace the
    # kernel allows one only where a full one is visible.
    _mount("proc", f"{new}/proc", "proc", MS_NOSUID | MS_NODEV | MS_NOEXEC)
    os.chdir(new)
    _check(_libc.syscall(SYS_PIVOT_ROOT, b".", b".old"), "pivot_root")
    os.chdir("/")
    _check(_libc.umount2(b"/.old", MNT_DETACH), "detaching the old root")
    os.rmdir("/.old")
    _mount(None, "/", None, MS_REMOUNT | MS_BIND | MS_RDONLY | MS_NOSUID | MS_NODEV)
    socket.sethostname("exercise")
    if root and uid is not None:
        os.setgroups([])
        os.setgid(uid)
        os.setuid(uid)
        if os.getuid() != uid or os.geteuid() != uid:
            raise WorldError("could not drop privileges")
    os.chdir(WORKDIR)
    runtime = tuple(_runtime_paths())
    sys.path[:] = [PROJECT] + [p for p in sys.path  # the checkout's own entries go (its venv stays)
                               if p and (not (p == str(repo) or p.startswith(str(repo) + "/"))
                                         or os.path.realpath(p).startswith(runtime))]
    for module in list(sys.modules.values()):  # packages imported from the checkout import the rest from PROJECT
        path = getattr(module, "__path__", None)
        if isinstance(path, list) and any(p.startswith(str(repo) + "/") and not os.path.realpath(p).startswith(runtime)
                                          for p in path):
            module.__path__ = [PROJECT + p[len(str(repo)):] if p.startswith(str(repo) + "/")
                               and not os.path.realpath(p).startswith(runtime) else p for p in path]
    import importlib

    importlib.invalidate_caches()
    env = {k: v for k, v in os.environ.items() if k.startswith(("COURSE_", "OMP_", "MKL_", "OPENBLAS_", "LC_", "LANG"))
           or k in ("PATH", "VIRTUAL_ENV", "MPLBACKEND", "MUJOCO_GL", "PYTHONDONTWRITEBYTECODE")}
    env.update(HOME=HOME, TMPDIR="/tmp", PYTHONPATH=PROJECT, USER="student", LOGNAME="student")
    os.environ.clear()
    os.environ.update(env)


def _wait_as(child: int) -> None:
    """Outside the PID namespace: wait for its pid 1, then end as it ended."""
    import signal

    for fd in range(3, 1024):  # nothing of the exercise's pipes stays open here
        try:
            os.close(fd)
        except OSError:
            pass
    while True:
        try:
            _, status = os.waitpid(child, 0)
            break
        except InterruptedError:
            continue
        except ChildProcessError:
            os._exit(1)
    if os.WIFSIGNALED(status):
        sig = os.WTERMSIG(status)
        try:
            signal.signal(sig, signal.SIG_DFL)
            os.kill(os.getpid(), sig)
        except (OSError, ValueError):
            pass
        os._exit(128 + sig)
    os._exit(os.waitstatus_to_exitcode(status))


_AVAILABLE: tuple[bool, str] | None = None


def available() -> tuple[bool, str]:
    """Whether this machine lets the grader build the world (tried once, in a child that enters it)."""
    global _AVAILABLE
    if _AVAILABLE is not None:
        return _AVAILABLE
    from grader import REPO_ROOT

    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        try:
            enter(REPO_ROOT, 2_000_999_999 if os.geteuid() == 0 else None)
            refuse_unbounded_memory()
            # pid 1: the fds were closed by the waiter only, this process still has w
            ok = os.path.isdir(f"{PROJECT}/course") and not os.path.exists(str(REPO_ROOT / "solutions"))
            os.write(w, b"ok" if ok else b"the world was built, but not as whitelisted")
            os._exit(0)
        except BaseException as exc:  # noqa: BLE001
            try:
                os.write(w, f"{type(exc).__name__}: {exc}".encode()[:500])
            finally:
                os._exit(1)
    os.close(w)
    data = b""
    while chunk := os.read(r, 4096):
        data += chunk
    os.close(r)
    os.waitpid(pid, 0)
    _AVAILABLE = (data == b"ok", data.decode("utf-8", "replace") or "the test process died")
    return _AVAILABLE


UNSAFE_ENV = "GRADER_UNSAFE_NO_WORLD"  # set by ``grader check --unsafe``: grade without the world


def wanted() -> bool:
    return os.environ.get(UNSAFE_ENV) != "1"


# --------------------------------------------------------------------------- the judge's side: a cgroup

CGROUP_ROOT = Path("/sys/fs/cgroup")


def _own(ctrl: str) -> Path | None:
    """Where this process sits in hierarchy ``ctrl`` ('' = the v2 unified hierarchy)."""
    try:
        lines = Path("/proc/self/cgroup").read_text().splitlines()
    except OSError:
        return None
    for line in lines:
        hid, ctrls, path = line.split(":", 2)
        if ctrl == "" and hid == "0":
            base = CGROUP_ROOT / "unified" if (CGROUP_ROOT / "unified" / "cgroup.procs").exists() else CGROUP_ROOT
            return base / path.lstrip("/")
        if ctrl and ctrl in ctrls.split(","):
            return CGROUP_ROOT / ctrl / path.lstrip("/")
    return None


class Cgroup:
    """One student process's cgroup: :meth:`create` or None where the machine gives none to this user."""

    def __init__(self, dirs: dict[str, Path]):
        self.dirs = dirs

    @classmethod
    def create(cls, name: str, memory_bytes: int, pids_max: int) -> "Cgroup | None":
        v2 = _own("")
        if v2 is None or not (v2 / "cgroup.procs").exists():
            return None
        dirs: dict[str, Path] = {}
        try:
            dirs["v2"] = v2 / name
            dirs["v2"].mkdir()
            if (dirs["v2"] / "memory.max").exists():
                (dirs["v2"] / "memory.max").write_text(str(memory_bytes))
                if (dirs["v2"] / "memory.swap.max").exists():
                    (dirs["v2"] / "memory.swap.max").write_text("0")
            else:
                mem = _own("memory")
                if mem is not None and mem.is_dir():
                    dirs["memory"] = mem / name
                    dirs["memory"].mkdir()
                    (dirs["memory"] / "memory.limit_in_bytes").write_text(str(memory_bytes))
            if (dirs["v2"] / "pids.max").exists():
                (dirs["v2"] / "pids.max").write_text(str(pids_max))
            else:
                pids = _own("pids")
                if pids is not None and pids.is_dir():
                    dirs["pids"] = pids / name
                    dirs["pids"].mkdir()
                    (dirs["pids"] / "pids.max").write_text(str(pids_max))
            if not (dirs["v2"] / "cpu.stat").exists() or not (dirs["v2"] / "cgroup.kill").exists():
                raise OSError("no cpu.stat or cgroup.kill")
        except OSError:
            cls(dirs).remove()
            return None
        return cls(dirs)

    def add(self, pid: int) -> None:
        for d in self.dirs.values():
            (d / "cgroup.procs").write_text(str(pid))

    def cpu_s(self) -> float:
        try:
            with open(self.dirs["v2"] / "cpu.stat", "rb") as f:
                for line in f:
                    if line.startswith(b"usage_usec"):
                        return int(line.split()[1]) / 1e6
        except (OSError, ValueError, IndexError):
            pass
        return 0.0

    def pids(self) -> list[int]:
        try:
            return [int(x) for x in (self.dirs["v2"] / "cgroup.procs").read_text().split()]
        except (OSError, ValueError, KeyError):
            return []

    def kill(self) -> None:
        """Every process in it, at once, and wait until it is empty."""
        if "v2" not in self.dirs:
            return
        try:
            (self.dirs["v2"] / "cgroup.kill").write_text("1")
        except OSError:
            return
        for _ in range(1000):
            if not self.pids():
                return
            time.sleep(0.002)

    def remove(self) -> None:
        self.kill()
        for d in self.dirs.values():
            for _ in range(200):
                try:
                    d.rmdir()
                    break
                except FileNotFoundError:
                    break
                except OSError:
                    time.sleep(0.005)


def cgroup_name(judge_pid: int, student_pid: int) -> str:
    return f"grader-judge-{judge_pid}-student-{student_pid}"


def remove_leftovers(judge_pid: int) -> None:
    """The cgroups a judge that died left behind: everything in them killed, then removed."""
    prefix = cgroup_name(judge_pid, 0)[:-1]
    for ctrl in ("", "memory", "pids"):
        base = _own(ctrl)
        if base is None or not base.is_dir():
            continue
        try:
            names = [d for d in os.listdir(base) if d.startswith(prefix)]
        except OSError:
            continue
        for name in names:
            Cgroup({"v2": base / name} if ctrl == "" else {ctrl: base / name}).remove()
