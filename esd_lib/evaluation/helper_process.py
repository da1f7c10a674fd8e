"""Process plumbing for the Java helpers: a line-based child with a watchdog, and a singleton.

* :class:`_LineProcess` speaks UTF-8 lines to a child over stdin/stdout; every write and
  read is bounded by a :class:`_Watchdog` thread that kills the child when it does not
  answer in time, so no call can block forever.
* :class:`_SharedProcess` keeps one lazily started :class:`_LineProcess` per Python
  process, used under a lock, killed on any error, at exit (``atexit``) and never used
  by a forked child.
* :class:`MetricProcessError` / :class:`MetricTimeoutError` are what they raise.

Nothing here knows about Java: :mod:`esd_lib.java_helpers` runs METEOR and the
PTBTokenizer on top of it, and :mod:`esd_lib.metrics` re-exports the two errors.
"""

from __future__ import annotations

import atexit
import collections
import os
import subprocess
import threading
import time
from collections.abc import Callable

__all__ = ["DEFAULT_TIMEOUT", "MetricProcessError", "MetricTimeoutError"]


#: Seconds to wait for each answer of a Java helper (default of every ``timeout=``).
#: METEOR's first answer includes JVM start-up and loading its tables (about 9 s on an
#: idle core), so this is generous on purpose.
DEFAULT_TIMEOUT = 120.0


class MetricProcessError(RuntimeError):
    """A helper process (METEOR, PTBTokenizer) failed, died or answered out of step."""


class MetricTimeoutError(MetricProcessError, TimeoutError):
    """A helper process did not answer in time; it has been killed."""


# ---------------------------------------------------------------------------------------
# Process plumbing: a line-based child with a watchdog, and a per-process singleton
# ---------------------------------------------------------------------------------------


class _Watchdog:
    """Kills a process when an armed deadline passes.

    One daemon thread per process.  Killing the child is what unblocks a stuck
    ``readline`` (EOF) or ``write`` (broken pipe) in the caller's thread, which a plain
    timeout on a blocking pipe could not do.
    """

    def __init__(self, proc: subprocess.Popen) -> None:
        self._proc = proc
        self._cond = threading.Condition()
        self._deadline: float | None = None
        self._fired = False
        self._stopped = False
        threading.Thread(target=self._watch, name="esd-metrics-watchdog", daemon=True).start()

    def arm(self, seconds: float) -> None:
        with self._cond:
            self._deadline = time.monotonic() + seconds
            self._cond.notify()

    def disarm(self) -> bool:
        """Stop the clock; True when it had already fired (so the child is dead)."""
        with self._cond:
            self._deadline = None
            return self._fired

    def stop(self) -> None:
        with self._cond:
            self._stopped = True
            self._cond.notify()

    def _watch(self) -> None:
        with self._cond:
            while not self._stopped:
                if self._deadline is None:
                    self._cond.wait()
                    continue
                remaining = self._deadline - time.monotonic()
                if remaining > 0:
                    self._cond.wait(remaining)
                    continue
                self._fired = True
                self._deadline = None
                try:
                    self._proc.kill()
                except OSError:
                    pass


class _LineProcess:
    """A child process spoken to in UTF-8 lines over stdin/stdout, every step bounded.

    Any failure is reported as MetricProcessError (MetricTimeoutError for a timeout);
    the caller is expected to :meth:`kill` it then.  stderr is drained by a thread (a
    full stderr pipe would block the child) and its tail quoted in error messages.
    """

    def __init__(self, cmd: list[str], *, cwd: str | os.PathLike | None = None, name: str = "child") -> None:
        self.name = name
        self.owner_pid = os.getpid()
        self._timeout = 0.0
        self._proc = subprocess.Popen(cmd, cwd=cwd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE)
        self._stderr_tail: collections.deque[str] = collections.deque(maxlen=20)
        threading.Thread(target=self._drain_stderr, name=f"esd-{name}-stderr", daemon=True).start()
        self._watchdog = _Watchdog(self._proc)

    @property
    def alive(self) -> bool:
        return self._proc.poll() is None

    def send(self, line: str, timeout: float) -> None:
        self._timeout = timeout
        self._watchdog.arm(timeout)
        try:
            self._proc.stdin.write(line.encode("utf-8") + b"\n")
            self._proc.stdin.flush()
        except (OSError, ValueError) as exc:  # BrokenPipeError, or stdin already closed
            self._watchdog.disarm()
            raise self._failure("while writing") from exc
        if self._watchdog.disarm():
            raise self._failure("while writing")

    def readline(self, timeout: float) -> str:
        self._timeout = timeout
        self._watchdog.arm(timeout)
        try:
            raw = self._proc.stdout.readline()
        except (OSError, ValueError) as exc:
            self._watchdog.disarm()
            raise self._failure("while reading") from exc
        if self._watchdog.disarm() or not raw.endswith(b"\n"):  # timed out, or EOF: it died
            raise self._failure("while reading")
        return raw.decode("utf-8", "replace").rstrip("\r\n")

    def kill(self) -> None:
        """Kill now and release the pipes (safe to call repeatedly)."""
        self._watchdog.stop()
        try:
            self._proc.kill()
            self._proc.wait(timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            pass
        for pipe in (self._proc.stdin, self._proc.stdout):
            try:
                pipe.close()
            except (OSError, ValueError):
                pass

    def close(self, grace: float = 2.0) -> None:
        """Ask politely (EOF on stdin), then kill after ``grace`` seconds."""
        try:
            self._proc.stdin.close()
            self._proc.wait(timeout=grace)
        except (OSError, ValueError, subprocess.TimeoutExpired):
            pass
        self.kill()

    def _failure(self, when: str) -> MetricProcessError:
        if self._watchdog.disarm():
            return MetricTimeoutError(f"{self.name} did not answer within {self._timeout} s {when}; killed")
        try:
            self._proc.wait(timeout=2)  # let a crash finish so its exit code and stderr are known
        except subprocess.TimeoutExpired:
            pass
        err = " | ".join(self._stderr_tail)
        return MetricProcessError(f"{self.name} stopped {when} (exit code {self._proc.poll()}); stderr: {err[-1000:]}")

    def _drain_stderr(self) -> None:
        try:
            for raw in self._proc.stderr:
                self._stderr_tail.append(raw.decode("utf-8", "replace").rstrip())
        except (OSError, ValueError):
            pass


class _SharedProcess:
    """One lazily started :class:`_LineProcess` per Python process, used under a lock.

    ``run(fn)`` hands the live process to ``fn``; if ``fn`` raises anything (including
    a timeout or KeyboardInterrupt) the process is killed and forgotten, so the next
    call starts a clean one, and the lock is always released.  The process is closed at
    interpreter exit, and a forked child never uses (or kills) its parent's process.
    """

    def __init__(self, factory: Callable[[], _LineProcess]) -> None:
        self._factory = factory
        self._lock = threading.Lock()
        self._proc: _LineProcess | None = None
        # At exit, do not wait long for a lock some daemon thread may hold: just kill.
        atexit.register(self.close, lock_timeout=1.0)
        if hasattr(os, "register_at_fork"):
            os.register_at_fork(after_in_child=self._forget_after_fork)

    def run(self, fn: Callable[[_LineProcess], object], *, lock_timeout: float = DEFAULT_TIMEOUT):
        # Bounded wait: another thread's exchange is itself bounded by its timeouts.
        if not self._lock.acquire(timeout=lock_timeout):
            raise MetricTimeoutError(f"helper process busy for more than {lock_timeout} s")
        try:
            if self._proc is None or not self._proc.alive:
                if self._proc is not None:
                    self._proc.kill()
                self._proc = None
                self._proc = self._factory()
            proc = self._proc  # local: close() may drop self._proc from another thread
            try:
                return fn(proc)
            except BaseException:
                proc.kill()
                if self._proc is proc:
                    self._proc = None
                raise
        finally:
            self._lock.release()

    @property
    def pid(self) -> int | None:
        """OS pid of the running child, if any (for tests and diagnostics)."""
        proc = self._proc
        return proc._proc.pid if proc is not None and proc.alive else None

    def close(self, lock_timeout: float = 5.0) -> None:
        """Stop the child.  Never blocks for long: if the lock is still held after
        ``lock_timeout`` s (an exchange in another thread), the child is killed without it."""
        got_lock = self._lock.acquire(timeout=lock_timeout)
        try:
            proc, self._proc = self._proc, None
            if proc is not None and proc.owner_pid == os.getpid():
                proc.close() if got_lock else proc.kill()
        finally:
            if got_lock:
                self._lock.release()

    def _forget_after_fork(self) -> None:
        # The child inherited the parent's pipes and maybe a held lock: start afresh.
        self._lock = threading.Lock()
        self._proc = None

