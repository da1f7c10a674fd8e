"""Running Java for the caption metrics (METEOR, the PTB tokenizer): found and probed once per
process, fed through pipes by threads, killed with its children after a timeout, never left running.

:func:`require_java` is the check every Java user starts with (a clear :class:`JavaNotFoundError`
with how to install it); :func:`run_java` is one guarded run, or a two-turn dialogue (METEOR's
``-stdio`` protocol).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import tempfile
import threading
from collections.abc import Callable
from typing import IO

#: Seconds ``java -version`` may take.  Probed once per process and executable, good or bad,
#: so a broken or hanging java costs this once, not on every call.
JAVA_PROBE_TIMEOUT = 20.0

# English locale: Java formats and parses numbers by locale, and under e.g. a German one
# METEOR misreads its own "0.25".  UTF-8: Java 17 still takes its default charset from the locale.
JAVA_FLAGS = ("-Duser.language=en", "-Duser.country=US", "-Dfile.encoding=UTF-8")


class JavaNotFoundError(RuntimeError):
    """Java is needed (METEOR, PTB tokenisation) but is missing or does not start."""


class MetricProcessError(RuntimeError):
    """A Java tool (METEOR, PTBTokenizer) failed or printed something unexpected."""


class MetricTimeoutError(MetricProcessError, TimeoutError):
    """A Java tool did not finish in time; it has been killed."""


INSTALL_HINT = (
    "{purpose} needs Java 8 or later (`java` on PATH). Install it with e.g. "
    "`sudo apt-get install default-jre-headless` (Debian/Ubuntu) or "
    "`conda install -c conda-forge openjdk`. BLEU, ROUGE_L and CIDEr work without Java: "
    "pass metrics=('BLEU-1', 'BLEU-2', 'BLEU-3', 'BLEU-4', 'ROUGE_L', 'CIDEr') and "
    "tokenizer='simple' (or 'auto')."
)


# `java -version` outcome per executable: None when it works, else what went wrong.
JAVA_PROBES: dict[str, str | None] = {}


def require_java(purpose: str) -> str:
    """Path of a working ``java`` executable, or raise JavaNotFoundError."""
    java = shutil.which("java")
    if java is None:
        raise JavaNotFoundError("Java was not found on PATH. " + INSTALL_HINT.format(purpose=purpose))
    if java not in JAVA_PROBES:
        JAVA_PROBES[java] = probe_java(java)
    if JAVA_PROBES[java] is not None:
        raise JavaNotFoundError(f"{JAVA_PROBES[java]}. " + INSTALL_HINT.format(purpose=purpose))
    return java


def probe_java(java: str) -> str | None:
    """Run ``java -version`` once: a broken install (a stub, a wrong architecture, a hang)
    then fails here with a clear message instead of obscurely inside METEOR."""
    try:
        proc = subprocess.Popen([java, "-version"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                start_new_session=True)  # its own process group: a hang is killed with its children
    except OSError as exc:
        return f"{java} does not start ({exc})"
    try:
        _, stderr = proc.communicate(timeout=JAVA_PROBE_TIMEOUT)
    except subprocess.TimeoutExpired:
        return f"`{java} -version` did not finish within {JAVA_PROBE_TIMEOUT} s"
    finally:
        kill_group(proc)
    if proc.returncode != 0:
        return f"`{java} -version` failed (exit {proc.returncode}): {stderr.decode(errors='replace').strip()[-500:]}"
    return None


def kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL ``proc`` and every process it started (its process group, from ``start_new_session``), then
    reap it: a hanging java's children must not outlive it."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.kill()  # a no-op once it has exited
    proc.wait()


def run_java(args: list[str], *, purpose: str, timeout: float, lines: list[str],
              reply: Callable[[list[str]], list[str]] | None = None) -> str:
    """stdout of ``java JAVA_FLAGS args`` fed ``lines``, then EOF; killed after ``timeout`` s.

    With ``reply``, a dialogue: once java has answered each of ``lines`` with a line, it is
    fed ``reply(those answers)`` too.  Threads write while this one reads, and stderr goes to
    a file, so that no full pipe can block either side.
    """
    java = require_java(purpose)
    with tempfile.TemporaryFile() as stderr:
        try:
            proc = subprocess.Popen([java, *JAVA_FLAGS, *args], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                    stderr=stderr, start_new_session=True)  # killed with its children
        except OSError as exc:
            raise JavaNotFoundError(f"{java} does not start ({exc}). " + INSTALL_HINT.format(purpose=purpose)) from exc
        timed_out = threading.Event()
        killer = threading.Timer(timeout, lambda: (timed_out.set(), kill_group(proc)))
        killer.start()
        feeders: list[threading.Thread] = []
        try:
            answers: list[str] = []
            if reply is not None:
                feeders.append(feed(proc.stdin, lines, close=False))
                answers = [proc.stdout.readline().decode("utf-8", "replace") for _ in lines]
                # All answered: the next turn.  Else java has stopped, and its output says why.
                lines = reply([a[:-1] for a in answers]) if all(a.endswith("\n") for a in answers) else []
                feeders[0].join()  # it has read all of the first turn (or stopped)
            feeders.append(feed(proc.stdin, lines, close=True))
            out = "".join(answers) + proc.stdout.read().decode("utf-8", "replace")
            proc.wait()
        finally:
            killer.cancel()
            kill_group(proc)  # also whatever it started, once it has exited too
            for thread in feeders:
                thread.join()
            for stream in (proc.stdin, proc.stdout):
                with contextlib.suppress(OSError):
                    stream.close()
        if timed_out.is_set():
            raise MetricTimeoutError(f"{purpose} did not finish within {timeout} s; killed")
        if proc.returncode != 0:
            stderr.seek(0)
            err = stderr.read().decode("utf-8", "replace").strip()[-1000:]
            raise MetricProcessError(f"{purpose} failed (exit {proc.returncode}): {err}")
    return out


def feed(stream: IO[bytes], lines: list[str], *, close: bool) -> threading.Thread:
    """A started thread writing ``lines`` to ``stream`` (closing it if ``close``)."""
    def write() -> None:
        try:
            stream.write("".join(line + "\n" for line in lines).encode("utf-8"))
            stream.flush()
            if close:
                stream.close()
        except OSError:  # BrokenPipeError: java has stopped reading; its exit status says why
            pass

    thread = threading.Thread(target=write, daemon=True)
    thread.start()
    return thread
