"""Caption metrics (BLEU-1..4, METEOR, ROUGE_L, CIDEr) via pycocoevalcap, hardened.

The one entry point most callers need is :func:`caption_metrics`::

    refs = {"img1": ["a living room with a couch and a tv", "a couch in front of a tv"], ...}
    cands = {"img1": "a living room with a sofa", ...}
    caption_metrics(refs, cands)                         # all seven metrics
    caption_metrics(refs, cands, metrics=("BLEU-4", "CIDEr"))

What it does, in order:

1. Validates the inputs (same ids on both sides, non-empty lists of strings).
2. Sanitises every caption: line breaks and the METEOR field separator ``|||`` are
   replaced by spaces and runs of whitespace collapsed.  A newline or ``|||`` inside a
   caption would otherwise desynchronise the line-based METEOR protocol and make every
   later score wrong (or hang).
3. Tokenises references and candidates like the COCO caption evaluation does
   (Stanford PTBTokenizer, lower-cased, punctuation removed) -- or, where asked or where
   Java is missing, with :func:`simple_tokenize`, a pure-Python approximation.
4. Scores the *whole corpus in one call* with pycocoevalcap's Bleu, Meteor protocol,
   Rouge and Cider scorers.  CIDEr(-D) takes its document frequencies from the
   references passed in, so scoring images one at a time is meaningless: a corpus of a
   single image always scores CIDEr 0 (its idf is log(1) = 0).

Java (8 or later) is needed for METEOR and for PTB tokenisation; BLEU, ROUGE_L and CIDEr
are pure Python.  pycocoevalcap's own Java wrappers are not used because they hard-code
their command (no locale, no timeout), keep a lock that stays held after any exception
(so the interpreter can hang at exit), and write temporary files into site-packages.
Instead this module talks to the jars that ship with pycocoevalcap directly:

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

import atexit
import collections
import math
import os
import re
import shutil
import subprocess
import threading
import time
import warnings
from collections.abc import Callable, Hashable, Iterable, Mapping
from pathlib import Path

from pycocoevalcap.bleu.bleu import Bleu
from pycocoevalcap.cider.cider import Cider
from pycocoevalcap.rouge.rouge import Rouge
from pycocoevalcap.meteor import meteor as _pkg_meteor
from pycocoevalcap.tokenizer import ptbtokenizer as _pkg_ptb
from pycocoevalcap.tokenizer.ptbtokenizer import PUNCTUATIONS as _PTB_PUNCTUATIONS

__all__ = [
    "ALL_METRICS",
    "JavaNotFoundError",
    "MetricProcessError",
    "MetricTimeoutError",
    "caption_metrics",
    "close_meteor",
    "meteor_score",
    "ptb_tokenize",
    "simple_tokenize",
    "sanitise_caption",
]

#: Metric names, in the order results are returned.
ALL_METRICS: tuple[str, ...] = ("BLEU-1", "BLEU-2", "BLEU-3", "BLEU-4", "METEOR", "ROUGE_L", "CIDEr")
_BLEU_METRICS = ALL_METRICS[:4]
_TOKENIZERS = ("ptb", "simple", "auto")

#: Seconds to wait for each answer of a Java helper (default of every ``timeout=``).
#: METEOR's first answer includes JVM start-up and loading its tables (about 9 s on an
#: idle core), so this is generous on purpose.
DEFAULT_TIMEOUT = 120.0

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


class MetricProcessError(RuntimeError):
    """A helper process (METEOR, PTBTokenizer) failed, died or answered out of step."""


class MetricTimeoutError(MetricProcessError, TimeoutError):
    """A helper process did not answer in time; it has been killed."""


_INSTALL_HINT = (
    "{purpose} needs Java 8 or later (`java` on PATH). Install it with e.g. "
    "`sudo apt-get install default-jre-headless` (Debian/Ubuntu) or "
    "`conda install -c conda-forge openjdk`. BLEU, ROUGE_L and CIDEr work without Java: "
    "pass metrics=('BLEU-1', 'BLEU-2', 'BLEU-3', 'BLEU-4', 'ROUGE_L', 'CIDEr') and "
    "tokenizer='simple' (or 'auto')."
)


# ---------------------------------------------------------------------------------------
# Public entry point
# ---------------------------------------------------------------------------------------


def caption_metrics(
    references: Mapping[Hashable, list[str]],
    candidates: Mapping[Hashable, str],
    metrics: Iterable[str] | str | None = None,
    *,
    tokenizer: str = "auto",
    timeout: float = DEFAULT_TIMEOUT,
) -> dict[str, float]:
    """Corpus-level COCO caption metrics of ``candidates`` against ``references``.

    Args:
        references: image id -> non-empty list of reference captions (raw text).
        candidates: image id -> the one generated caption (raw text).  Must have exactly
            the same ids as ``references``.
        metrics: names to compute, a subset of :data:`ALL_METRICS` (``"BLEU-1"`` ..
            ``"BLEU-4"``, ``"METEOR"``, ``"ROUGE_L"``, ``"CIDEr"``); a single name may be
            given as a string.  ``None`` (default) computes all of them.
        tokenizer: ``"ptb"`` -- Stanford PTBTokenizer as in the COCO evaluation (needs
            Java); ``"simple"`` -- :func:`simple_tokenize`, pure Python, close to but
            not guaranteed identical with PTB; ``"auto"`` (default) -- PTB when Java
            works, otherwise ``"simple"`` with a warning.  METEOR needs Java whatever the
            tokenizer.
        timeout: seconds to wait for each answer of a Java process before killing it.

    Returns:
        ``{name: score}`` for the requested metrics, in :data:`ALL_METRICS` order, as
        plain floats.  BLEU/METEOR/ROUGE_L lie in [0, 1]; CIDEr is usually in [0, ~3].

    Raises:
        ValueError: bad inputs (mismatched ids, empty reference lists, non-strings,
            unknown metric or tokenizer names).
        JavaNotFoundError: METEOR or ``tokenizer="ptb"`` requested without a working Java.
        MetricProcessError: a Java helper failed or timed out (subclass
            :class:`MetricTimeoutError`); the next call starts afresh.

    Note:
        Score the whole evaluation corpus in one call.  CIDEr weighs n-grams by document
        frequencies computed from the references passed in; a single image therefore
        always scores CIDEr 0, and per-image calls do not average to the corpus score.
    """
    selected = _select_metrics(metrics)
    if tokenizer not in _TOKENIZERS:
        raise ValueError(f"tokenizer must be one of {_TOKENIZERS}, got {tokenizer!r}")
    _validate(references, candidates)
    if "CIDEr" in selected and len(references) < 2:
        warnings.warn(
            "CIDEr of a single image is always 0 (document frequencies come from the "
            "references passed in): score the whole corpus in one call.",
            stacklevel=2,
        )

    # Fail early, before any tokenising, when METEOR cannot run.
    if "METEOR" in selected:
        _require_java("METEOR")
    tokenizer = _resolve_tokenizer(tokenizer)

    ids = list(references)
    refs = {i: [sanitise_caption(c) for c in references[i]] for i in ids}
    cands = {i: [sanitise_caption(candidates[i])] for i in ids}
    if tokenizer == "ptb":
        # One Java run for references and candidates together; PTB works line by line,
        # so this gives the same tokens as two runs.
        both = ptb_tokenize({**{("ref", i): refs[i] for i in ids},
                             **{("cand", i): cands[i] for i in ids}}, timeout=timeout)
        gts = {i: both[("ref", i)] for i in ids}
        res = {i: both[("cand", i)] for i in ids}
    else:
        gts = {i: [simple_tokenize(c) for c in refs[i]] for i in ids}
        res = {i: [simple_tokenize(c) for c in cands[i]] for i in ids}

    scores: dict[str, float] = {}
    if any(m in selected for m in _BLEU_METRICS):
        bleu, _ = Bleu(4).compute_score(gts, res, verbose=0)  # verbose=0: no prints
        scores.update(zip(_BLEU_METRICS, map(float, bleu)))
    if "METEOR" in selected:
        scores["METEOR"], _ = meteor_score(gts, res, timeout=timeout)
    if "ROUGE_L" in selected:
        scores["ROUGE_L"] = float(Rouge().compute_score(gts, res)[0])
    if "CIDEr" in selected:
        scores["CIDEr"] = float(Cider().compute_score(gts, res)[0])
    return {m: scores[m] for m in ALL_METRICS if m in selected}


# ---------------------------------------------------------------------------------------
# Input checks and caption clean-up
# ---------------------------------------------------------------------------------------


def _select_metrics(metrics: Iterable[str] | str | None) -> tuple[str, ...]:
    """Normalise ``metrics=`` to a tuple of known names (raises ValueError otherwise)."""
    if metrics is None:
        return ALL_METRICS
    names = (metrics,) if isinstance(metrics, str) else tuple(metrics)
    unknown = [m for m in names if m not in ALL_METRICS]
    if unknown:
        raise ValueError(f"unknown metric(s) {unknown}; choose from {list(ALL_METRICS)}")
    if not names:
        raise ValueError(f"metrics is empty; choose from {list(ALL_METRICS)} or pass None")
    return tuple(m for m in ALL_METRICS if m in names)


def _validate(references: Mapping, candidates: Mapping) -> None:
    """Raise ValueError with a precise message when the inputs are malformed."""
    if not isinstance(references, Mapping) or not isinstance(candidates, Mapping):
        raise ValueError("references and candidates must be dicts keyed by image id")
    if not references:
        raise ValueError("references is empty: nothing to score")
    ref_ids, cand_ids = set(references), set(candidates)
    if ref_ids != cand_ids:
        def show(ids: set) -> str:
            ids = sorted(ids, key=repr)
            more = f" ... (+{len(ids) - 10} more)" if len(ids) > 10 else ""
            return ", ".join(map(repr, ids[:10])) + more

        parts = []
        if ref_ids - cand_ids:
            parts.append(f"ids without a candidate: {show(ref_ids - cand_ids)}")
        if cand_ids - ref_ids:
            parts.append(f"ids without references: {show(cand_ids - ref_ids)}")
        raise ValueError("references and candidates must have the same ids; " + "; ".join(parts))
    for i, refs in references.items():
        # A bare string would otherwise be taken as a list of one-letter references.
        if isinstance(refs, str) or not isinstance(refs, (list, tuple)):
            raise ValueError(f"references[{i!r}] must be a list of strings, got {type(refs).__name__}")
        if not refs:
            raise ValueError(f"references[{i!r}] is empty: every image needs at least one reference")
        bad = [r for r in refs if not isinstance(r, str)]
        if bad:
            raise ValueError(f"references[{i!r}] holds non-strings: {bad[:3]!r}")
    for i, cand in candidates.items():
        if not isinstance(cand, str):
            raise ValueError(f"candidates[{i!r}] must be a string, got {type(cand).__name__}")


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


def _resolve_tokenizer(tokenizer: str) -> str:
    """Turn ``"auto"`` into ``"ptb"`` or ``"simple"``; check ``"ptb"`` can run."""
    if tokenizer == "ptb":
        _require_java("PTB tokenisation (tokenizer='ptb')")
    elif tokenizer == "auto":
        if _java_available():
            return "ptb"
        warnings.warn(
            "Java not found: tokenising with simple_tokenize() instead of the Stanford "
            "PTBTokenizer; scores may differ slightly from published COCO-style numbers.",
            stacklevel=3,
        )
        return "simple"
    return tokenizer


# ---------------------------------------------------------------------------------------
# Tokenisers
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


# PTB output tokens that pycocoevalcap drops, plus '"' (PTB rewrites it as `` or '').
_SIMPLE_DROP = frozenset(_PTB_PUNCTUATIONS) | {'"'}
# PTB spells brackets like this and, because pycocoevalcap lower-cases *before*
# comparing with its upper-case "-LRB-", keeps them as tokens; mimic that.
_BRACKETS = {"(": "-lrb-", ")": "-rrb-", "[": "-lsb-", "]": "-rsb-", "{": "-lcb-", "}": "-rcb-"}
_SIMPLE_TOKEN = re.compile(
    r"""\w+(?=n't\b)          # "do" of "don't" (PTB: do n't)
      | n't\b                 # the "n't"
      | '(?:s|re|ve|ll|d|m)\b # clitics: 's 're 've 'll 'd 'm
      | \w+(?:[-./&]\w+|'(?!(?:s|re|ve|ll|d|m)\b)\w+)*
                              # words, incl. t-shirt, 3.5, cat/dog, at&t, o'clock
      | \.\.\.|--             # multi-character punctuation
      | \S                    # any other single symbol
    """,
    re.VERBOSE,
)


def simple_tokenize(caption: str) -> str:
    """Pure-Python stand-in for PTB tokenisation as the COCO evaluation uses it.

    Lower-cases, splits off punctuation and English clitics (``don't`` -> ``do n't``,
    ``it's`` -> ``it 's``), drops the punctuation tokens pycocoevalcap drops
    (``. , ; : ! ? - -- ... ' ` "``) and returns the tokens joined by single spaces.
    Brackets become ``-lrb-`` etc. and are kept, exactly as with PTB.  It agrees with
    PTB on ordinary captions; it differs on rarer things such as abbreviations with a
    final dot (PTB keeps ``u.s.``), Unicode quotes and dashes, or URLs.
    """
    tokens = _SIMPLE_TOKEN.findall(sanitise_caption(caption).lower())
    tokens = [_BRACKETS.get(t, t) for t in tokens]
    return " ".join(t for t in tokens if t not in _SIMPLE_DROP)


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


_METEOR = _SharedProcess(_start_meteor)
