"""Caption metrics (BLEU-1..4, METEOR, ROUGE_L, CIDEr) via pycocoevalcap, hardened.

The entry points most callers need are :func:`caption_metrics` for one corpus and
:func:`caption_metrics_many` for several (one results-table row each)::

    refs = {"img1": ["a living room with a couch and a tv", "a couch in front of a tv"], ...}
    cands = {"img1": "a living room with a sofa", ...}
    caption_metrics(refs, cands)                         # all seven metrics
    caption_metrics(refs, cands, metrics=("BLEU-4", "CIDEr"))
    caption_metrics_many({"ppo": (refs, cands_ppo), "random": (refs, cands_random)})

They validate the inputs, sanitise every caption (:func:`sanitise_caption`: the Java tools
read one caption per line, so a line break inside one would shift all later captions onto
the wrong image), tokenise like the COCO evaluation (Stanford PTBTokenizer, or the
pure-Python :func:`simple_tokenize` where asked or where Java is missing) and score each
corpus on its own.  Pass a *whole* corpus at once: CIDEr(-D) takes its document frequencies
from the corpus's references, so a corpus of a single image always scores CIDEr 0.

BLEU, ROUGE_L and CIDEr are pycocoevalcap's pure-Python scorers.  METEOR and PTB need Java
8+ and use the jars shipped with pycocoevalcap, but not its wrappers (no locale, no timeout,
a METEOR process left running).  Here a call starts Java twice however many corpora it
scores (plus a ``java -version`` probe once per process): one PTBTokenizer run for every
caption, and one METEOR process that speaks pycocoevalcap's ``-stdio`` protocol (the
statistics of every caption, then the scores of every corpus), so a results table pays
METEOR's start-up (~5-10 s, mostly table loading) once, not once per row.  Each run has a
timeout, and none outlives the call.

The guarded Java runs (probe, timeout, pipes, killing) are :mod:`esd_lib.evaluation.java`.
"""

from __future__ import annotations

import itertools
import re
import warnings
from collections.abc import Callable, Hashable, Iterable, Mapping
from pathlib import Path

from pycocoevalcap.bleu.bleu import Bleu
from pycocoevalcap.cider.cider import Cider
from pycocoevalcap.meteor import meteor as coco_meteor
from pycocoevalcap.rouge.rouge import Rouge
from pycocoevalcap.tokenizer import ptbtokenizer as coco_ptb

from esd_lib.evaluation.java import (
    JavaNotFoundError,
    MetricProcessError,
    MetricTimeoutError,
    require_java,
    run_java,
)

__all__ = ["ALL_METRICS", "DEFAULT_TIMEOUT", "JavaNotFoundError", "MetricProcessError", "MetricTimeoutError",
           "caption_metrics", "caption_metrics_many", "meteor_score", "ptb_tokenize", "sanitise_caption",
           "simple_tokenize"]

#: Metric names, in the order results are returned.
ALL_METRICS: tuple[str, ...] = ("BLEU-1", "BLEU-2", "BLEU-3", "BLEU-4", "METEOR", "ROUGE_L", "CIDEr")
BLEU_METRICS = ALL_METRICS[:4]
TOKENIZERS = ("ptb", "simple", "auto")

#: Seconds one Java run (one PTB tokenisation, one METEOR dialogue) may take before it is
#: killed.  METEOR takes ~5-10 s to start and load its tables, then scores ~700-1200 captions/s.
DEFAULT_TIMEOUT = 600.0
METEOR_JAR = Path(coco_meteor.__file__).with_name(coco_meteor.METEOR_JAR)
CORENLP_JAR = Path(coco_ptb.__file__).with_name(coco_ptb.STANFORD_CORENLP_3_4_1_JAR)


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
    return _score_corpora({0: (references, candidates)}, metrics, tokenizer, timeout, label=lambda _: "")[0]


def caption_metrics_many(
    corpora: Mapping[Hashable, tuple[Mapping[Hashable, list[str]], Mapping[Hashable, str]]],
    metrics: Iterable[str] | str | None = None,
    *,
    tokenizer: str = "auto",
    timeout: float = DEFAULT_TIMEOUT,
) -> dict[Hashable, dict[str, float]]:
    """``{name: caption_metrics(references, candidates, metrics)}`` for ``corpora``, faster.

    ``corpora`` maps a name (e.g. a results-table row) to a ``(references, candidates)``
    pair.  Each corpus is scored on its own (CIDEr's document frequencies too), but all share
    one PTB run and one METEOR process.  Messages about one corpus start with ``corpus <name>:``;
    the other arguments, the result per corpus and the exceptions are :func:`caption_metrics`'s.
    """
    if not isinstance(corpora, Mapping) or not corpora:
        raise ValueError("corpora must be a non-empty dict: name -> (references, candidates)")
    for name, pair in corpora.items():
        if not isinstance(pair, (tuple, list)) or len(pair) != 2:
            raise ValueError(f"corpus {name!r}: must be a (references, candidates) pair, got {type(pair).__name__}")
    return _score_corpora(corpora, metrics, tokenizer, timeout, label="corpus {!r}: ".format)


def _score_corpora(corpora: Mapping, metrics: Iterable[str] | str | None, tokenizer: str, timeout: float, *,
                   label: Callable[[Hashable], str]) -> dict[Hashable, dict[str, float]]:
    """The work of both entry points; ``label(name)`` prefixes messages about one corpus."""
    selected = _select_metrics(metrics)
    if tokenizer not in TOKENIZERS:
        raise ValueError(f"tokenizer must be one of {TOKENIZERS}, got {tokenizer!r}")
    for name, (references, candidates) in corpora.items():
        try:
            _validate(references, candidates)
        except ValueError as exc:
            raise ValueError(label(name) + str(exc)) from None
        if "CIDEr" in selected and len(references) < 2:
            warnings.warn(label(name) + "CIDEr of a single image is always 0 (document frequencies come from the "
                          "references passed in): score the whole corpus in one call.", stacklevel=3)
    if "METEOR" in selected:  # fail before tokenising when METEOR cannot run anyway
        require_java("METEOR")
    tokenizer = _resolve_tokenizer(tokenizer)

    names = list(corpora)
    pairs = _tokenise([corpora[name] for name in names], tokenizer, timeout)  # [(gts, res)] per corpus
    for name, (gts, _) in zip(names, pairs, strict=True):
        if "CIDEr" in selected and not any(r for refs in gts.values() for r in refs):
            # pycocoevalcap would die on max() of its empty document frequencies.
            raise ValueError(label(name) + "CIDEr needs at least one non-empty reference, but every reference "
                             "is empty after sanitising and tokenising")

    meteor = _meteor_many(pairs, timeout=timeout) if "METEOR" in selected else None
    results: dict[Hashable, dict[str, float]] = {}
    for k, (name, (gts, res)) in enumerate(zip(names, pairs, strict=True)):
        scores: dict[str, float] = {}
        if any(m in selected for m in BLEU_METRICS):
            bleu, _ = Bleu(4).compute_score(gts, res, verbose=0)  # verbose=0: no prints
            scores.update(zip(BLEU_METRICS, map(float, bleu), strict=True))
        if meteor is not None:
            scores["METEOR"] = meteor[k][0]
        if "ROUGE_L" in selected:
            scores["ROUGE_L"] = float(Rouge().compute_score(gts, res)[0])
        if "CIDEr" in selected:
            scores["CIDEr"] = float(Cider().compute_score(gts, res)[0])
        results[name] = {m: scores[m] for m in ALL_METRICS if m in selected}
    return results


def _tokenise(corpora: list[tuple[Mapping, Mapping]], tokenizer: str,
              timeout: float) -> list[tuple[dict[Hashable, list[str]], dict[Hashable, list[str]]]]:
    """``(gts, res)``, pycocoevalcap's format, tokenised, of each ``(references, candidates)``."""
    captions: dict[Hashable, list[str]] = {}  # keyed by the corpus's position, as ids may repeat
    for k, (refs, cands) in enumerate(corpora):
        captions.update({(k, "ref", i): refs[i] for i in refs})
        captions.update({(k, "cand", i): [cands[i]] for i in refs})
    if tokenizer == "ptb":  # one Java run: PTB works line by line, so the tokens are those of many runs
        tokens = ptb_tokenize(captions, timeout=timeout)
    else:
        tokens = {key: [simple_tokenize(c) for c in caps] for key, caps in captions.items()}
    return [({i: tokens[(k, "ref", i)] for i in refs}, {i: tokens[(k, "cand", i)] for i in refs})
            for k, (refs, _) in enumerate(corpora)]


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
        require_java("PTB tokenisation (tokenizer='ptb')")
    elif tokenizer == "auto":
        try:
            require_java("PTB tokenisation")
            return "ptb"
        except JavaNotFoundError:
            pass
        warnings.warn(
            "Java not found: tokenising with simple_tokenize() instead of the Stanford "
            "PTBTokenizer; scores may differ slightly from published COCO-style numbers.",
            stacklevel=4,  # the caller of caption_metrics(_many)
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
    out = run_java(["-cp", str(CORENLP_JAR), "edu.stanford.nlp.process.PTBTokenizer", "-preserveLines",
                     "-lowerCase"], purpose="PTB tokenisation", lines=[c for _, c in flat], timeout=timeout)
    lines = out.split("\n")  # -preserveLines: one line out, ending in "\n", per line in
    if len(lines) != len(flat) + 1 or lines[-1] != "":
        raise MetricProcessError(f"PTBTokenizer returned {len(lines) - 1} lines for {len(flat)} captions")
    result: dict[Hashable, list[str]] = {key: [] for key in captions}
    for (key, _), line in zip(flat, lines[:-1], strict=True):
        result[key].append(" ".join(w for w in line.rstrip().split(" ") if w and w not in PTB_PUNCTUATIONS))
    return result


# --- METEOR ---

METEOR_ARGS = ("-Xmx2G", "-jar", str(METEOR_JAR), "-", "-", "-stdio", "-l", "en", "-norm")  # as pycocoevalcap
METEOR_STATS = re.compile(r"[0-9.E-]+(?: [0-9.E-]+)*")  # "5.0 2.0 3.0 ..." (23 numbers)


def meteor_score(
    gts: Mapping[Hashable, list[str]], res: Mapping[Hashable, list[str]], *, timeout: float = DEFAULT_TIMEOUT
) -> tuple[float, list[float]]:
    """METEOR 1.5 like ``pycocoevalcap.meteor.Meteor.compute_score``, on *tokenised* text.

    ``gts``: id -> non-empty list of references; ``res``: id -> one-element list with the
    candidate (pycocoevalcap's format).  Returns ``(corpus score, per-image scores)`` in the
    order of ``gts``.  Captions are sanitised again here, so direct callers are safe from
    line breaks too.
    """
    return _meteor_many([(gts, res)], timeout=timeout)[0]


def _meteor_many(corpora: list[tuple[Mapping[Hashable, list[str]], Mapping[Hashable, list[str]]]], *,
                 timeout: float) -> list[tuple[float, list[float]]]:
    """:func:`meteor_score` of each ``(gts, res)``, all in one METEOR process.

    pycocoevalcap's ``-stdio`` dialogue with the lines it writes, so its very doubles, but
    with all lines of a turn at once: first ``SCORE ||| ref 1 ||| ... ||| hyp`` for every
    caption of every corpus, each answered with a line of statistics; then one
    ``EVAL ||| stats 1 ||| ... ||| stats K`` per corpus, answered with the K per-caption
    scores and then the corpus score; then EOF.
    """
    for gts, res in corpora:
        if not gts or set(gts) != set(res) or any(len(res[i]) != 1 or not gts[i] for i in gts):
            raise ValueError("gts and res must have the same ids, gts non-empty lists of references and res "
                             "lists of exactly one caption")
    # Sanitised, a caption holds no "|||" and no double space (all pycocoevalcap's _stat
    # removes from it), and the line ends in " ||| " + candidate: an empty one is kept too.
    score_lines = [" ||| ".join(["SCORE", *map(sanitise_caption, gts[i]), sanitise_caption(res[i][0])])
                   for gts, res in corpora for i in gts]
    bounds = list(itertools.accumulate((len(gts) for gts, _ in corpora), initial=0))  # corpus k: bounds[k:k + 2]

    def eval_lines(stats: list[str]) -> list[str]:
        bad = [line for line in stats if not METEOR_STATS.fullmatch(line)]
        if bad:
            raise MetricProcessError(f"METEOR answered a SCORE line with {bad[0][:300]!r}, not statistics")
        return [" ||| ".join(["EVAL", *stats[a:b]]) for a, b in itertools.pairwise(bounds)]

    out = run_java(list(METEOR_ARGS), purpose="METEOR", lines=score_lines, reply=eval_lines, timeout=timeout)
    answers = out.splitlines()
    if len(answers) != 2 * len(score_lines) + len(corpora):
        raise MetricProcessError(f"METEOR answered {len(answers)} lines to {len(score_lines)} SCORE and "
                                 f"{len(corpora)} EVAL lines, not {2 * len(score_lines) + len(corpora)}: "
                                 f"{out[-500:]!r}")
    try:
        values = [float(v) for v in answers[len(score_lines):]]
    except ValueError as exc:
        raise MetricProcessError(f"METEOR printed a score that is not a number: {exc}") from None
    # Corpus k's answers follow the bounds[k] caption scores and k corpus scores before them.
    return [(values[b + k], values[a + k:b + k]) for k, (a, b) in enumerate(itertools.pairwise(bounds))]
