"""Caption metrics (BLEU-1..4, METEOR, ROUGE_L, CIDEr) via pycocoevalcap, hardened.

The one entry point most callers need is :func:`caption_metrics`::

    refs = {"img1": ["a living room with a couch and a tv", "a couch in front of a tv"], ...}
    cands = {"img1": "a living room with a sofa", ...}
    caption_metrics(refs, cands)                         # all seven metrics
    caption_metrics(refs, cands, metrics=("BLEU-4", "CIDEr"))

It validates the inputs, sanitises every caption (:func:`sanitise_caption`: the Java tools
read one caption per line, so a line break inside one would shift all later captions onto
the wrong image), tokenises like the COCO evaluation (Stanford PTBTokenizer, or the
pure-Python :func:`simple_tokenize` where asked or where Java is missing) and scores the
corpus.  Pass the *whole* corpus in one call: CIDEr(-D) takes its document frequencies from
the references passed in, so a corpus of a single image always scores CIDEr 0.

BLEU, ROUGE_L and CIDEr are pycocoevalcap's pure-Python scorers.  METEOR and PTB need Java
8+ and use the jars shipped with pycocoevalcap, but not its wrappers, which hard-code their
command (no locale, no timeout) and write temporary files into site-packages.  Here each
Java run is one ``subprocess.run`` with a timeout: METEOR scores the corpus in one batch
run on files in a temporary directory (the very numbers of pycocoevalcap's ``-stdio``
protocol), the PTBTokenizer reads stdin.  No Java process outlives a call.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Hashable, Iterable, Mapping
from pathlib import Path

from pycocoevalcap.bleu.bleu import Bleu
from pycocoevalcap.cider.cider import Cider
from pycocoevalcap.meteor import meteor as coco_meteor
from pycocoevalcap.rouge.rouge import Rouge
from pycocoevalcap.tokenizer import ptbtokenizer as coco_ptb

__all__ = ["ALL_METRICS", "DEFAULT_TIMEOUT", "JavaNotFoundError", "MetricProcessError", "MetricTimeoutError",
           "caption_metrics", "meteor_score", "ptb_tokenize", "sanitise_caption", "simple_tokenize"]

#: Metric names, in the order results are returned.
ALL_METRICS: tuple[str, ...] = ("BLEU-1", "BLEU-2", "BLEU-3", "BLEU-4", "METEOR", "ROUGE_L", "CIDEr")
BLEU_METRICS = ALL_METRICS[:4]
TOKENIZERS = ("ptb", "simple", "auto")

#: Seconds one Java run (a whole METEOR corpus, one PTB tokenisation) may take before it is
#: killed.  METEOR takes ~10 s to start and load its tables, then scores ~700-1200 captions/s.
DEFAULT_TIMEOUT = 600.0
#: Seconds ``java -version`` may take.  Probed once per process and executable, good or bad,
#: so a broken or hanging java costs this once, not on every call.
JAVA_PROBE_TIMEOUT = 20.0

METEOR_JAR = Path(coco_meteor.__file__).with_name(coco_meteor.METEOR_JAR)
CORENLP_JAR = Path(coco_ptb.__file__).with_name(coco_ptb.STANFORD_CORENLP_3_4_1_JAR)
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
        candidates: image id -> the one generated caption (raw text), same ids as ``references``.
        metrics: a subset of :data:`ALL_METRICS`, or one name as a string; ``None``
            (default) computes all of them.
        tokenizer: ``"ptb"`` -- Stanford PTBTokenizer as in the COCO evaluation (needs
            Java); ``"simple"`` -- :func:`simple_tokenize`, pure Python, close to but not
            guaranteed identical with PTB; ``"auto"`` (default) -- PTB when Java works,
            otherwise ``"simple"`` with a warning.  METEOR needs Java whatever the tokenizer.
        timeout: seconds each Java run may take before it is killed.

    Returns:
        ``{name: score}`` for the requested metrics, in :data:`ALL_METRICS` order, as plain
        floats.  BLEU/METEOR/ROUGE_L lie in [0, 1]; CIDEr is usually in [0, ~3].

    Raises:
        ValueError: bad inputs (mismatched ids, empty reference lists, non-strings, unknown
            metric or tokenizer names, CIDEr with every reference empty).
        JavaNotFoundError: METEOR or ``tokenizer="ptb"`` requested without a working Java.
        MetricProcessError: a Java tool failed, or timed out (:class:`MetricTimeoutError`).
    """
    selected = _select_metrics(metrics)
    if tokenizer not in TOKENIZERS:
        raise ValueError(f"tokenizer must be one of {TOKENIZERS}, got {tokenizer!r}")
    _validate(references, candidates)
    if "CIDEr" in selected and len(references) < 2:
        warnings.warn("CIDEr of a single image is always 0 (document frequencies come from the references "
                      "passed in): score the whole corpus in one call.", stacklevel=2)
    if "METEOR" in selected:  # fail before tokenising when METEOR cannot run anyway
        _require_java("METEOR")
    tokenizer = _resolve_tokenizer(tokenizer)

    ids = list(references)
    if tokenizer == "ptb":
        # One Java run for both sides; PTB works line by line, so the tokens are those of two runs.
        both = ptb_tokenize({**{("ref", i): references[i] for i in ids},
                             **{("cand", i): [candidates[i]] for i in ids}}, timeout=timeout)
        gts = {i: both[("ref", i)] for i in ids}
        res = {i: both[("cand", i)] for i in ids}
    else:
        gts = {i: [simple_tokenize(c) for c in references[i]] for i in ids}
        res = {i: [simple_tokenize(candidates[i])] for i in ids}
    if "CIDEr" in selected and not any(r for i in ids for r in gts[i]):
        # pycocoevalcap would die on max() of its empty document frequencies.
        raise ValueError("CIDEr needs at least one non-empty reference, but every reference is "
                         "empty after sanitising and tokenising")

    scores: dict[str, float] = {}
    if any(m in selected for m in BLEU_METRICS):
        bleu, _ = Bleu(4).compute_score(gts, res, verbose=0)  # verbose=0: no prints
        scores.update(zip(BLEU_METRICS, map(float, bleu), strict=True))
    if "METEOR" in selected:
        scores["METEOR"], _ = meteor_score(gts, res, timeout=timeout)
    if "ROUGE_L" in selected:
        scores["ROUGE_L"] = float(Rouge().compute_score(gts, res)[0])
    if "CIDEr" in selected:
        scores["CIDEr"] = float(Cider().compute_score(gts, res)[0])
    return {m: scores[m] for m in ALL_METRICS if m in selected}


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
    if not candidates:
        raise ValueError("candidates is empty: nothing to score")
    missing, extra = set(references) - set(candidates), set(candidates) - set(references)
    if missing or extra:
        def show(ids: set) -> str:  # ten at most, so that a wholesale mismatch stays readable
            more = f" ... (+{len(ids) - 10} more)" if len(ids) > 10 else ""
            return ", ".join(map(repr, sorted(ids, key=repr)[:10])) + more

        parts = [f"ids without {what}: {show(ids)}" for what, ids in (("a candidate", missing), ("references", extra))
                 if ids]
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
    """Caption made safe for the line-based Java tools.

    Removes the METEOR field separator ``|||`` and turns every line break (and any other
    whitespace run) into a single space.  Tokens are unchanged: PTB and METEOR split on
    whitespace anyway.
    """
    return " ".join(caption.replace("|||", " ").split())


# --- Tokenisers ---


def _resolve_tokenizer(tokenizer: str) -> str:
    """Turn ``"auto"`` into ``"ptb"`` or ``"simple"``; check ``"ptb"`` can run."""
    if tokenizer == "ptb":
        _require_java("PTB tokenisation (tokenizer='ptb')")
    elif tokenizer == "auto":
        try:
            _require_java("PTB tokenisation")
            return "ptb"
        except JavaNotFoundError:
            pass
        warnings.warn(
            "Java not found: tokenising with simple_tokenize() instead of the Stanford "
            "PTBTokenizer; scores may differ slightly from published COCO-style numbers.",
            stacklevel=3,
        )
        return "simple"
    return tokenizer


PTB_PUNCTUATIONS = frozenset(coco_ptb.PUNCTUATIONS)
# PTB output tokens that pycocoevalcap drops, plus '"' (PTB rewrites it as `` or '').
SIMPLE_DROP = PTB_PUNCTUATIONS | {'"'}
# PTB spells brackets like this and, because pycocoevalcap lower-cases *before*
# comparing with its upper-case "-LRB-", keeps them as tokens; mimic that.
BRACKETS = {"(": "-lrb-", ")": "-rrb-", "[": "-lsb-", "]": "-rsb-", "{": "-lcb-", "}": "-rcb-"}
SIMPLE_TOKEN = re.compile(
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
    tokens = SIMPLE_TOKEN.findall(sanitise_caption(caption).lower())
    tokens = [BRACKETS.get(t, t) for t in tokens]
    return " ".join(t for t in tokens if t not in SIMPLE_DROP)


def ptb_tokenize(
    captions: Mapping[Hashable, list[str]], *, timeout: float = DEFAULT_TIMEOUT
) -> dict[Hashable, list[str]]:
    """Tokenise like ``pycocoevalcap.tokenizer.PTBTokenizer`` (same jar, same options).

    ``captions`` maps an id to a list of raw strings (not pycocoevalcap's
    ``[{"caption": ...}]`` records); the result maps the same ids to lists of space-joined,
    lower-cased tokens with PTB punctuation removed.  Captions are sanitised first so that
    output lines stay aligned with them.
    """
    flat = [(key, sanitise_caption(c)) for key, caps in captions.items() for c in caps]
    if not flat:
        return {key: [] for key in captions}
    text = "".join(c + "\n" for _, c in flat)
    out = _run_java(["-cp", str(CORENLP_JAR), "edu.stanford.nlp.process.PTBTokenizer", "-preserveLines",
                     "-lowerCase"], purpose="PTB tokenisation", stdin=text.encode("utf-8"), timeout=timeout)
    lines = out.split("\n")  # -preserveLines: one line out, ending in "\n", per line in
    if len(lines) != len(flat) + 1 or lines[-1] != "":
        raise MetricProcessError(f"PTBTokenizer returned {len(lines) - 1} lines for {len(flat)} captions")
    result: dict[Hashable, list[str]] = {key: [] for key in captions}
    for (key, _), line in zip(flat, lines[:-1], strict=True):
        result[key].append(" ".join(w for w in line.rstrip().split(" ") if w and w not in PTB_PUNCTUATIONS))
    return result


# --- METEOR ---

METEOR_SEGMENT = re.compile(r"^Segment (\d+) score:\s*(\S+)$", re.MULTILINE)
METEOR_FINAL = re.compile(r"^Final score:\s*(\S+)$", re.MULTILINE)


def meteor_score(
    gts: Mapping[Hashable, list[str]], res: Mapping[Hashable, list[str]], *, timeout: float = DEFAULT_TIMEOUT
) -> tuple[float, list[float]]:
    """METEOR 1.5 like ``pycocoevalcap.meteor.Meteor.compute_score``, on *tokenised* text.

    ``gts``: id -> non-empty list of references; ``res``: id -> one-element list with the
    candidate (pycocoevalcap's format).  Returns ``(corpus score, per-image scores)`` in the
    order of ``gts``, from one batch run of the jar.  Captions are sanitised again here, so
    direct callers are safe from line breaks too.
    """
    if set(gts) != set(res):
        raise ValueError("gts and res must have the same ids")
    if any(len(res[i]) != 1 for i in gts):
        raise ValueError("res must map every id to a list of exactly one caption")
    if any(not gts[i] for i in gts):
        raise ValueError("gts must map every id to a non-empty list of references")
    # Batch mode wants the same number of references per segment.  Padding with copies of
    # the last one leaves every score unchanged: METEOR keeps the best-scoring reference, and
    # whether it keeps the first or the last of tied ones, appended copies of the last one
    # cannot make it pick a reference with other statistics.
    n_refs = max(len(gts[i]) for i in gts)
    hyps = [sanitise_caption(res[i][0]) for i in gts]
    refs = [sanitise_caption(r) for i in gts for r in [*gts[i], *[gts[i][-1]] * (n_refs - len(gts[i]))]]
    with tempfile.TemporaryDirectory(prefix="esd-meteor-") as tmp:
        Path(tmp, "hyp.txt").write_text("".join(h + "\n" for h in hyps), encoding="utf-8")
        Path(tmp, "ref.txt").write_text("".join(r + "\n" for r in refs), encoding="utf-8")
        # cwd=tmp: whatever METEOR writes lands in the temporary directory too.
        out = _run_java(["-Xmx2G", "-jar", str(METEOR_JAR), "hyp.txt", "ref.txt", "-l", "en", "-norm",
                         "-r", str(n_refs)], purpose="METEOR", timeout=timeout, cwd=tmp)
    segments = METEOR_SEGMENT.findall(out)
    final = METEOR_FINAL.search(out)
    if [int(k) for k, _ in segments] != list(range(1, len(hyps) + 1)) or final is None:
        raise MetricProcessError(f"METEOR printed {len(segments)} segment scores for {len(hyps)} captions "
                                 f"{'and' if final else 'but no'} final score: {out[-500:]!r}")
    try:
        return float(final.group(1)), [float(s) for _, s in segments]
    except ValueError as exc:
        raise MetricProcessError(f"METEOR printed a score that is not a number: {exc}") from None


# --- Running Java ---

# `java -version` outcome per executable: None when it works, else what went wrong.
JAVA_PROBES: dict[str, str | None] = {}


def _require_java(purpose: str) -> str:
    """Path of a working ``java`` executable, or raise JavaNotFoundError."""
    java = shutil.which("java")
    if java is None:
        raise JavaNotFoundError("Java was not found on PATH. " + INSTALL_HINT.format(purpose=purpose))
    if java not in JAVA_PROBES:
        JAVA_PROBES[java] = _probe_java(java)
    if JAVA_PROBES[java] is not None:
        raise JavaNotFoundError(f"{JAVA_PROBES[java]}. " + INSTALL_HINT.format(purpose=purpose))
    return java


def _probe_java(java: str) -> str | None:
    """Run ``java -version`` once: a broken install (a stub, a wrong architecture, a hang)
    then fails here with a clear message instead of obscurely inside METEOR."""
    try:
        run = subprocess.run([java, "-version"], capture_output=True, timeout=JAVA_PROBE_TIMEOUT)
    except subprocess.TimeoutExpired:
        return f"`{java} -version` did not finish within {JAVA_PROBE_TIMEOUT} s"
    except OSError as exc:
        return f"{java} does not start ({exc})"
    if run.returncode != 0:
        return f"`{java} -version` failed (exit {run.returncode}): {run.stderr.decode(errors='replace').strip()[-500:]}"
    return None


def _run_java(args: list[str], *, purpose: str, timeout: float, stdin: bytes | None = None,
              cwd: str | None = None) -> str:
    """stdout of ``java JAVA_FLAGS args``; killed after ``timeout`` s (MetricTimeoutError)."""
    java = _require_java(purpose)
    try:
        run = subprocess.run([java, *JAVA_FLAGS, *args], input=stdin, capture_output=True, timeout=timeout, cwd=cwd)
    except subprocess.TimeoutExpired as exc:  # subprocess.run has already killed it
        raise MetricTimeoutError(f"{purpose} did not finish within {timeout} s; killed") from exc
    except OSError as exc:
        raise JavaNotFoundError(f"{java} does not start ({exc}). " + INSTALL_HINT.format(purpose=purpose)) from exc
    if run.returncode != 0:
        err = run.stderr.decode("utf-8", "replace").strip()[-1000:]
        raise MetricProcessError(f"{purpose} failed (exit {run.returncode}): {err}")
    return run.stdout.decode("utf-8", "replace")
