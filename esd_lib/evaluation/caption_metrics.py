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

This module holds that orchestration, the input checks and :func:`simple_tokenize`.
Java (8 or later) is needed for METEOR and for PTB tokenisation; BLEU, ROUGE_L and CIDEr
are pure Python.  The Java side lives in two modules whose public names are re-exported
here (so ``from esd_lib.evaluation.caption_metrics import meteor_score`` and the like keep working):

* :mod:`esd_lib.java_helpers` -- Java detection (:class:`JavaNotFoundError`),
  :func:`sanitise_caption`, :func:`ptb_tokenize`, :func:`meteor_score` and
  :func:`close_meteor` with the one persistent METEOR process;
* :mod:`esd_lib.helper_process` -- the plumbing under them: a line-based child process
  with a watchdog (timeouts, kill, ``atexit``), and :class:`MetricProcessError` /
  :class:`MetricTimeoutError`.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Hashable, Iterable, Mapping

from pycocoevalcap.bleu.bleu import Bleu
from pycocoevalcap.cider.cider import Cider
from pycocoevalcap.rouge.rouge import Rouge
from pycocoevalcap.tokenizer.ptbtokenizer import PUNCTUATIONS as _PTB_PUNCTUATIONS

from esd_lib.evaluation.java import (  # re-exported: the public Java-side names stay importable from here
    DEFAULT_TIMEOUT,
    JavaNotFoundError,
    MetricProcessError,
    MetricTimeoutError,
    _java_available,
    _require_java,
    close_meteor,
    meteor_score,
    ptb_tokenize,
    sanitise_caption,
)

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


# ---------------------------------------------------------------------------------------
# Tokenisers
# ---------------------------------------------------------------------------------------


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
