"""The Java helpers behind the caption metrics: METEOR 1.5 and the Stanford PTBTokenizer.

:mod:`esd_lib.metrics` is the entry point and re-exports this module's public names.
This module holds:

* Java discovery: :class:`JavaNotFoundError`, with an install hint, when ``java`` is
  missing or does not start;
* :func:`sanitise_caption`, which keeps captions safe for the line-based protocols;
* :func:`ptb_tokenize`, and :func:`meteor_score` / :func:`close_meteor` with the one
  shared METEOR process.

The process plumbing they run on (watchdog, timeouts, kill, ``atexit``) and its errors
:class:`MetricProcessError` / :class:`MetricTimeoutError` are in
:mod:`esd_lib.helper_process`.

pycocoevalcap's own Java wrappers are not used because they hard-code their command (no
locale, no timeout), keep a lock that stays held after any exception (so the interpreter
can hang at exit), and write temporary files into site-packages.  Instead this module
talks to the jars that ship with pycocoevalcap directly:

* METEOR: ONE long-lived ``java -jar meteor-1.5.jar - - -stdio -l en -norm`` process per
  Python process, started lazily, reused, killed at exit (``atexit``), after a fork in
  the child, and on any error or timeout (the next call starts a fresh one).  Every
  write and read is bounded by a watchdog that kills the process when it does not
  answer in time, so no call can block forever.
* PTBTokenizer: one short ``java ... edu.stanford.nlp.process.PTBTokenizer`` run per
  call, fed on stdin, with a timeout.

Both run with an English locale (``-Duser.language=en -Duser.country=US``) because
Java parses numbers by locale: under e.g. a German locale METEOR's ``EVAL`` parser
(java.util.Scanner) rejects its own ``2.0`` statistics and the process dies.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from collections.abc import Hashable, Mapping
from pathlib import Path

from pycocoevalcap.meteor import meteor as _pkg_meteor
from pycocoevalcap.tokenizer import ptbtokenizer as _pkg_ptb
from pycocoevalcap.tokenizer.ptbtokenizer import PUNCTUATIONS as _PTB_PUNCTUATIONS

from esd_lib.evaluation.helper_process import (
    DEFAULT_TIMEOUT,
    MetricProcessError,
    MetricTimeoutError,
    _LineProcess,
    _SharedProcess,
)

__all__ = [
    "DEFAULT_TIMEOUT",
    "JavaNotFoundError",
    "MetricProcessError",
    "MetricTimeoutError",
    "close_meteor",
    "meteor_score",
    "ptb_tokenize",
    "sanitise_caption",
]


# The jars shipped with pycocoevalcap (importing its modules starts no Java).
_METEOR_JAR = Path(_pkg_meteor.__file__).parent / _pkg_meteor.METEOR_JAR
_CORENLP_JAR = Path(_pkg_ptb.__file__).parent / _pkg_ptb.STANFORD_CORENLP_3_4_1_JAR

# English locale so METEOR reads and writes "0.25", never "0,25"; UTF-8 so non-ASCII captions
# survive whatever locale the machine runs under (Java 17 still derives its default
# charset from the locale).
_JAVA_FLAGS = ("-Duser.language=en", "-Duser.country=US", "-Dfile.encoding=UTF-8")


# ---------------------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------------------


class JavaNotFoundError(RuntimeError):
    """Java is needed (METEOR, PTB tokenisation) but is missing or does not start."""


_INSTALL_HINT = (
    "{purpose} needs Java 8 or later (`java` on PATH). Install it with e.g. "
    "`sudo apt-get install default-jre-headless` (Debian/Ubuntu) or "
    "`conda install -c conda-forge openjdk`. BLEU, ROUGE_L and CIDEr work without Java: "
    "pass metrics=('BLEU-1', 'BLEU-2', 'BLEU-3', 'BLEU-4', 'ROUGE_L', 'CIDEr') and "
    "tokenizer='simple' (or 'auto')."
)


# ---------------------------------------------------------------------------------------
# Caption clean-up
# ---------------------------------------------------------------------------------------


def sanitise_caption(caption: str) -> str:
    """Caption made safe for the line-based Java protocols.

    Removes the METEOR field separator ``|||`` and turns every line break (and any other
    whitespace run) into a single space.  Tokens are unchanged: PTB splits on whitespace
    anyway, and pycocoevalcap's own wrappers already replace newlines (PTB) and drop
    ``|||`` from candidates (METEOR).
    """
    return " ".join(caption.replace("|||", " ").split())


# ---------------------------------------------------------------------------------------
# Java discovery
# ---------------------------------------------------------------------------------------

_WORKING_JAVAS: set[str] = set()  # paths that already ran `java -version` successfully


def _require_java(purpose: str) -> str:
    """Path of a working ``java`` executable, or raise JavaNotFoundError."""
    java = shutil.which("java")
    if java is None:
        raise JavaNotFoundError("Java was not found on PATH. " + _INSTALL_HINT.format(purpose=purpose))
    if java not in _WORKING_JAVAS:
        # Catch a broken install (e.g. a stub or wrong architecture) with a clear message
        # here rather than as an obscure failure of the METEOR protocol later.
        try:
            run = subprocess.run([java, "-version"], capture_output=True, timeout=60)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise JavaNotFoundError(f"{java} does not start ({exc}). " + _INSTALL_HINT.format(purpose=purpose)) from exc
        if run.returncode != 0:
            err = run.stderr.decode(errors="replace").strip()[-500:]
            raise JavaNotFoundError(
                f"`{java} -version` failed (exit {run.returncode}): {err} " + _INSTALL_HINT.format(purpose=purpose)
            )
        _WORKING_JAVAS.add(java)
    return java


def _java_available() -> bool:
    try:
        _require_java("PTB tokenisation")
    except JavaNotFoundError:
        return False
    return True


# ---------------------------------------------------------------------------------------
# PTBTokenizer
# ---------------------------------------------------------------------------------------


def ptb_tokenize(
    captions: Mapping[Hashable, list[str]], *, timeout: float = DEFAULT_TIMEOUT
) -> dict[Hashable, list[str]]:
    """Tokenise like ``pycocoevalcap.tokenizer.PTBTokenizer`` (same jar, same options).

    ``captions`` maps an id to a list of raw strings (not pycocoevalcap's
    ``[{"caption": ...}]`` records); the result maps the same ids to lists of
    space-joined, lower-cased tokens with PTB punctuation removed.  Captions are
    sanitised first (see :func:`sanitise_caption`) so that output lines stay aligned.
    Unlike the package's wrapper this feeds Java on stdin (no temporary file inside
    site-packages), forces an English locale and UTF-8, and kills Java after
    ``timeout`` seconds.
    """
    java = _require_java("PTB tokenisation")
    flat = [(key, sanitise_caption(c)) for key, caps in captions.items() for c in caps]
    if not flat:
        return {key: [] for key in captions}
    cmd = [java, *_JAVA_FLAGS, "-cp", str(_CORENLP_JAR), "edu.stanford.nlp.process.PTBTokenizer",
           "-preserveLines", "-lowerCase"]
    text = "\n".join(c for _, c in flat) + "\n"
    try:
        run = subprocess.run(cmd, input=text.encode("utf-8"), capture_output=True, timeout=timeout)
    except OSError as exc:
        raise JavaNotFoundError(f"{java} does not start ({exc}). " + _INSTALL_HINT.format(purpose="PTB tokenisation")) from exc
    except subprocess.TimeoutExpired as exc:  # subprocess.run has already killed it
        raise MetricTimeoutError(f"PTBTokenizer did not finish within {timeout} s; killed") from exc
    if run.returncode != 0:
        err = run.stderr.decode("utf-8", "replace").strip()[-1000:]
        raise MetricProcessError(f"PTBTokenizer failed (exit {run.returncode}): {err}")
    # -preserveLines gives one output line per input line, each ending in "\n".
    lines = run.stdout.decode("utf-8", "replace").split("\n")
    if len(lines) != len(flat) + 1 or lines[-1] != "":
        raise MetricProcessError(f"PTBTokenizer returned {len(lines) - 1} lines for {len(flat)} captions")
    result: dict[Hashable, list[str]] = {key: [] for key in captions}
    for (key, _), line in zip(flat, lines):
        result[key].append(" ".join(w for w in line.rstrip().split(" ") if w and w not in _PTB_PUNCTUATIONS))
    return result


# ---------------------------------------------------------------------------------------
# METEOR
# ---------------------------------------------------------------------------------------


def meteor_score(
    gts: Mapping[Hashable, list[str]], res: Mapping[Hashable, list[str]], *, timeout: float = DEFAULT_TIMEOUT
) -> tuple[float, list[float]]:
    """METEOR 1.5 like ``pycocoevalcap.meteor.Meteor.compute_score``, on *tokenised* text.

    ``gts``: id -> list of references; ``res``: id -> one-element list with the
    candidate (pycocoevalcap's format).  Returns ``(corpus score, per-image scores)``
    in the order of ``gts``.  Captions are sanitised again here, so direct callers are
    safe from ``\\n``/``|||`` too.  Uses the module's single METEOR process (started on
    first use, restarted after any failure); raises JavaNotFoundError without Java.
    """
    if set(gts) != set(res):
        raise ValueError("gts and res must have the same ids")
    if any(len(res[i]) != 1 for i in gts):
        raise ValueError("res must map every id to a list of exactly one caption")
    _require_java("METEOR")
    return _METEOR.run(lambda proc: _meteor_exchange(proc, gts, res, timeout), lock_timeout=timeout)


def _meteor_exchange(proc: "_LineProcess", gts: Mapping, res: Mapping, timeout: float) -> tuple[float, list[float]]:
    """The METEOR ``-stdio`` protocol, as pycocoevalcap speaks it.

    ``SCORE ||| ref1 ||| ... ||| refN ||| hyp`` answers one line of sufficient
    statistics; ``EVAL ||| stats1 ||| ... ||| statsK`` answers K per-segment scores
    and then the corpus score, one per line.
    """
    stats = []
    for i in gts:
        refs = [sanitise_caption(r) for r in gts[i]]
        hyp = sanitise_caption(res[i][0])
        proc.send(" ||| ".join(("SCORE", " ||| ".join(refs), hyp)), timeout)
        line = proc.readline(timeout).strip()
        # Statistics are a run of numbers; anything else means the protocol slipped.
        if not line or not all(_is_number(x) for x in line.split()):
            raise MetricProcessError(f"METEOR answered {line[:200]!r} to a SCORE line (desynchronised)")
        stats.append(line)
    proc.send("EVAL ||| " + " ||| ".join(stats), timeout)
    per_image = [_meteor_float(proc.readline(timeout)) for _ in stats]
    return _meteor_float(proc.readline(timeout)), per_image


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _meteor_float(line: str) -> float:
    try:
        value = float(line.strip())
    except ValueError:
        raise MetricProcessError(f"METEOR answered {line[:200]!r} instead of a score (desynchronised)") from None
    if math.isnan(value):
        raise MetricProcessError("METEOR answered NaN")
    return value


def _start_meteor() -> "_LineProcess":
    java = _require_java("METEOR")
    cmd = [java, "-Xmx2G", *_JAVA_FLAGS, "-jar", str(_METEOR_JAR), "-", "-", "-stdio", "-l", "en", "-norm"]
    try:
        return _LineProcess(cmd, cwd=_METEOR_JAR.parent, name="METEOR")
    except OSError as exc:
        raise JavaNotFoundError(f"{java} does not start ({exc}). " + _INSTALL_HINT.format(purpose="METEOR")) from exc


def close_meteor() -> None:
    """Stop the shared METEOR process now (it is also stopped at exit; the next
    :func:`meteor_score` starts a new one)."""
    _METEOR.close()


_METEOR = _SharedProcess(_start_meteor)
