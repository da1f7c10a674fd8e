"""Tests for esd_lib.evaluation.caption_metrics.

Every METEOR run starts a JVM and loads its tables (seconds), so the Java-backed checks
share module-scoped fixtures: the file runs our METEOR three times (caption_metrics,
caption_metrics_many, meteor_score) and pycocoevalcap's once.
Java failures (missing, broken, hanging, too slow, printing nonsense) are played by fake
``java`` scripts: milliseconds, no Java needed.
"""

from __future__ import annotations

import os
import shutil
import time

import pytest
from pycocoevalcap.bleu.bleu import Bleu
from pycocoevalcap.cider.cider import Cider
from pycocoevalcap.meteor.meteor import Meteor
from pycocoevalcap.rouge.rouge import Rouge
from pycocoevalcap.tokenizer.ptbtokenizer import PTBTokenizer

from esd_lib.evaluation import caption_metrics as M
from esd_lib.evaluation import java as J

REFERENCES = {
    "room_00": ["a living room with a couch and a tv", "a couch facing a television in a living room",
                "a small living room with a grey sofa", "a tv on a stand across from a couch"],
    "room_01": ["a kitchen with a fridge and a stove", "a white fridge next to a stove",
                "a small kitchen with wooden cabinets"],
    "room_02": ["a bedroom with a bed and a lamp", "a lamp on a nightstand beside a bed",
                "a double bed with white sheets", "a cozy bedroom with a bedside lamp", "a bed under a window"],
    "room_03": ["a bathroom with a sink and a toilet", "a white toilet beside a sink",
                "a small bathroom with a mirror over the sink"],
    "room_04": ["a dining room with a table and four chairs", "four chairs around a wooden table",
                "a dining table with chairs in a bright room", "a table set for dinner"],
    "room_05": ["an office with a desk and a computer", "a computer on a desk next to a chair",
                "a desk with a laptop and a lamp"],
    "room_06": ["a living room with a fireplace and two armchairs", "two armchairs in front of a fireplace",
                "a cozy room with a fireplace", "armchairs and a rug by the fire"],
    "room_07": ["a kitchen with a microwave above the stove", "a microwave over a stove in a kitchen",
                "a kitchen counter with a microwave", "a stove and a microwave"],
    "room_08": ["a bedroom with a wardrobe and a mirror", "a tall wardrobe next to a mirror",
                "a bed, a wardrobe and a mirror in a bedroom"],
    "room_09": ["a hallway with a coat rack and a door", "a coat rack next to the front door",
                "a narrow hallway leading to a door", "coats hanging by a door"],
}
CANDIDATES = {
    "room_00": "a living room with a couch and a television",
    "room_01": "a kitchen with a stove and a fridge",
    "room_02": "a bed next to a lamp in a bedroom",
    "room_03": "a bathroom with a toilet",
    "room_04": "a table with chairs in a dining room",
    "room_05": "a desk with a computer on it",
    "room_06": "a room with a fireplace and chairs",
    "room_07": "a microwave in a kitchen",
    "room_08": "a bedroom with a mirror",
    "room_09": "a door in a hallway",
}
PYTHON_ONLY = ("BLEU-1", "BLEU-2", "BLEU-3", "BLEU-4", "ROUGE_L", "CIDEr")

java = pytest.mark.skipif(shutil.which("java") is None, reason="needs Java")


def dirty(caption: str) -> str:
    """``caption`` with line breaks and METEOR separators that sanitise back to it."""
    return caption.replace(" a ", " a\n ", 1).replace(" with ", " |||with\r\n ", 1)


# ---------------------------------------------------------------------------------------
# Against pycocoevalcap itself
# ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ours():
    """Our seven scores of the corpus, given with line breaks and ``|||`` that must not matter."""
    dirty_refs = {k: [dirty(r) for r in v] for k, v in REFERENCES.items()}
    dirty_cands = {k: dirty(c) for k, c in CANDIDATES.items()}
    assert dirty_cands != CANDIDATES
    return M.caption_metrics(dirty_refs, dirty_cands, tokenizer="ptb")


def coco_tokens(refs: dict, cands: dict) -> tuple[dict, dict]:
    """``(gts, res)`` tokenised by pycocoevalcap's own PTBTokenizer."""
    tok = PTBTokenizer()
    return (tok.tokenize({k: [{"caption": c} for c in v] for k, v in refs.items()}),
            tok.tokenize({k: [{"caption": c}] for k, c in cands.items()}))


@pytest.fixture(scope="module")
def coco_meteor():
    """pycocoevalcap's METEOR: one persistent -stdio process for the whole file."""
    meteor = Meteor()
    yield meteor
    meteor.meteor_p.kill()  # as its __del__ would, whenever that runs, but closing every pipe
    meteor.meteor_p.communicate()


@pytest.fixture(scope="module")
def upstream(coco_meteor):
    """pycocoevalcap's tokens and its scorers' results, called directly as COCO does."""
    gts, res = coco_tokens(REFERENCES, CANDIDATES)
    bleu, _ = Bleu(4).compute_score(gts, res, verbose=0)
    meteor_value, meteor_per_image = coco_meteor.compute_score(gts, res)
    scores = {"BLEU-1": bleu[0], "BLEU-2": bleu[1], "BLEU-3": bleu[2], "BLEU-4": bleu[3],
              "METEOR": meteor_value, "ROUGE_L": Rouge().compute_score(gts, res)[0],
              "CIDEr": Cider().compute_score(gts, res)[0]}
    return gts, res, scores, meteor_per_image


@java
def test_matches_pycocoevalcap_scorers(ours, upstream):
    # ours was given dirty captions, so this also shows sanitising changes no token.
    _, _, expected, _ = upstream
    assert list(ours) == list(M.ALL_METRICS)
    assert all(type(v) is float for v in ours.values())
    for name, value in expected.items():
        assert ours[name] == pytest.approx(value, abs=1e-9), name
    # The same -stdio protocol, fed all at once: the very doubles.
    assert ours["METEOR"] == expected["METEOR"]
    assert 0.1 < ours["METEOR"] < 1 and ours["CIDEr"] > 0.1  # a real corpus, not all zeros


@java
def test_meteor_score_per_image_and_sanitised(upstream):
    gts, res, expected, per_image = upstream
    # Line breaks would shift METEOR's one-caption-per-line files: sanitised away.
    dirty_gts = {k: [dirty(r) for r in v] for k, v in gts.items()}
    dirty_res = {k: [dirty(c) for c in v] for k, v in res.items()}
    assert dirty_gts != gts and all(M.sanitise_caption(dirty(c)) == c for v in gts.values() for c in v)
    assert M.meteor_score(dirty_gts, dirty_res) == (expected["METEOR"], per_image)


@java
def test_ptb_tokenize_and_simple_tokenize_match_the_package(upstream):
    gts, res, _, _ = upstream
    assert M.ptb_tokenize({k: [dirty(r) for r in v] for k, v in REFERENCES.items()}) == gts
    # The pure-Python fallback agrees with PTB on this corpus ...
    assert {k: [M.simple_tokenize(c) for c in v] for k, v in REFERENCES.items()} == gts
    assert {k: [M.simple_tokenize(c)] for k, c in CANDIDATES.items()} == res
    # ... and on harder punctuation.
    tricky = ["A Living-room, with a \"couch\" (and) TV.", "It's a t-shirt; don't touch... 50% & 3.5!",
              "can't won't o'clock we're I'm", "a room: two chairs -- a lamp [x] {y}?", "the dogs' bed", ""]
    assert [M.simple_tokenize(s) for s in tricky] == M.ptb_tokenize({0: tricky})[0]


@java
def test_perfect_candidate_scores_bleu_1_near_one():
    perfect = {k: v[0] for k, v in REFERENCES.items()}
    scores = M.caption_metrics(REFERENCES, perfect, metrics=("BLEU-1", "BLEU-4", "ROUGE_L"))
    assert scores["BLEU-1"] == pytest.approx(1.0, abs=1e-6)
    assert scores["BLEU-4"] == pytest.approx(1.0, abs=1e-6)
    assert scores["ROUGE_L"] > 0.9


# ---------------------------------------------------------------------------------------
# Many corpora in one call
# ---------------------------------------------------------------------------------------

IDS = list(REFERENCES)
# Five corpora, as the rows of a results table: each its own CIDEr document frequencies, the
# same image ids in several, 1 to 5 references, an empty candidate.
CORPORA = {
    "dirty": ({k: [dirty(r) for r in v] for k, v in REFERENCES.items()}, {k: dirty(c) for k, c in CANDIDATES.items()}),
    "shifted": (REFERENCES, {k: CANDIDATES[IDS[(n + 1) % len(IDS)]] for n, k in enumerate(IDS)}),
    "half": ({k: REFERENCES[k] for k in IDS[:5]}, {k: CANDIDATES[k] for k in IDS[:5]}),
    "held_out_reference": ({k: v[:1] + v[2:] for k, v in REFERENCES.items()}, {k: v[1] for k, v in REFERENCES.items()}),
    ("tuple", 7): ({k: REFERENCES[k][-1:] for k in IDS[3:]},
                   {k: "" if k == IDS[4] else CANDIDATES[k] for k in IDS[3:]}),
}


@pytest.fixture(scope="module")
def many(tmp_path_factory):
    """caption_metrics_many of CORPORA, through a ``java`` that logs every start."""
    real_java, log = shutil.which("java"), tmp_path_factory.mktemp("java") / "starts.log"
    with pytest.MonkeyPatch.context() as mp:
        fake_java(mp, tmp_path_factory.mktemp("java"), f'echo "$*" >> {log}\nexec {real_java} "$@"')
        scores = M.caption_metrics_many(CORPORA, tokenizer="ptb")
    return scores, log.read_text().splitlines()


@java
def test_many_corpora_start_java_once_for_ptb_and_once_for_meteor(many):
    _, starts = many
    assert starts[0] == "-version"
    runs = starts[1:]
    assert [("PTBTokenizer" in r, "meteor-1.5.jar -" in r) for r in runs] == [(True, False), (False, True)]
    assert all(r.startswith(" ".join(J.JAVA_FLAGS)) for r in runs)  # the locale flags are kept


@java
def test_many_corpora_score_like_one_call_each(many, ours, coco_meteor):
    scores, _ = many
    assert list(scores) == list(CORPORA) and all(list(s) == list(M.ALL_METRICS) for s in scores.values())
    assert scores["dirty"] == ours  # one caption_metrics call, all seven metrics
    for name, (refs, cands) in CORPORA.items():
        # One call per corpus for the pure-Python metrics (one PTB run each) ...
        assert {m: scores[name][m] for m in PYTHON_ONLY} == M.caption_metrics(refs, cands, PYTHON_ONLY, tokenizer="ptb")
        # ... and for METEOR pycocoevalcap's own process, which one caption_metrics call matches
        # (given sanitised captions: it would split "dirty" ones on their line breaks).
        clean_refs = {k: [M.sanitise_caption(r) for r in v] for k, v in refs.items()}
        clean_cands = {k: M.sanitise_caption(c) for k, c in cands.items()}
        assert scores[name]["METEOR"] == coco_meteor.compute_score(*coco_tokens(clean_refs, clean_cands))[0], name
    assert len({s["CIDEr"] for s in scores.values()}) == len(CORPORA)


def test_many_corpora_without_java_score_like_one_call_each():
    scores = M.caption_metrics_many(CORPORA, PYTHON_ONLY, tokenizer="simple")
    assert scores == {name: M.caption_metrics(*pair, PYTHON_ONLY, tokenizer="simple") for name, pair in CORPORA.items()}


def test_many_corpora_errors_name_the_corpus():
    good = (REFERENCES, CANDIDATES)
    with pytest.raises(ValueError, match=r"^corpus 'ppo': references\['a'\] is empty"):
        M.caption_metrics_many({"ok": good, "ppo": ({"a": []}, {"a": "x"})})
    with pytest.raises(ValueError, match=r"^corpus \('random', 2\): references and candidates must have the same ids"):
        M.caption_metrics_many({"ok": good, ("random", 2): (REFERENCES, {"room_00": "a room"})})
    with pytest.raises(ValueError, match=r"^corpus 3: must be a \(references, candidates\) pair, got dict"):
        M.caption_metrics_many({3: REFERENCES})
    with pytest.raises(ValueError, match="corpora must be a non-empty dict"):
        M.caption_metrics_many({})
    with pytest.raises(ValueError, match="^corpus 'blank': CIDEr needs at least one non-empty reference"):
        M.caption_metrics_many({"ok": good, "blank": ({"a": [""], "b": ["..."]}, {"a": "x", "b": "y"})},
                               metrics="CIDEr", tokenizer="simple")
    with pytest.warns(UserWarning, match="^corpus 'one': CIDEr of a single image"):
        M.caption_metrics_many({"ok": good, "one": ({"a": ["a room"]}, {"a": "a room"})}, "CIDEr", tokenizer="simple")


# ---------------------------------------------------------------------------------------
# Without a (working) Java
# ---------------------------------------------------------------------------------------


def test_missing_java(monkeypatch):
    monkeypatch.setattr(J.shutil, "which", lambda name, *a, **k: None)
    with pytest.raises(M.JavaNotFoundError, match="METEOR needs Java 8.*apt-get install default-jre-headless"):
        M.caption_metrics(REFERENCES, CANDIDATES)
    with pytest.raises(M.JavaNotFoundError, match="conda install -c conda-forge openjdk"):
        M.caption_metrics(REFERENCES, CANDIDATES, metrics="METEOR", tokenizer="simple")
    with pytest.raises(M.JavaNotFoundError):
        M.caption_metrics(REFERENCES, CANDIDATES, metrics="BLEU-4", tokenizer="ptb")

    with pytest.warns(UserWarning, match="simple_tokenize"):
        auto = M.caption_metrics(REFERENCES, CANDIDATES, metrics=PYTHON_ONLY)  # tokenizer="auto"
    assert list(auto) == list(PYTHON_ONLY)
    assert auto == M.caption_metrics(REFERENCES, CANDIDATES, metrics=PYTHON_ONLY, tokenizer="simple")
    assert 0 < auto["BLEU-4"] < auto["BLEU-1"] < 1 and auto["CIDEr"] > 0


@java
def test_python_only_metrics_without_java_equal_ptb_ones(monkeypatch, ours):
    # simple_tokenize agrees with PTB on this corpus, so the numbers are the same.
    monkeypatch.setattr(J.shutil, "which", lambda name, *a, **k: None)
    simple = M.caption_metrics(REFERENCES, CANDIDATES, metrics=PYTHON_ONLY, tokenizer="simple")
    for name in PYTHON_ONLY:
        assert simple[name] == pytest.approx(ours[name], abs=1e-12)


def test_java_that_does_not_start(monkeypatch):
    monkeypatch.setattr(J, "JAVA_PROBES", {})
    monkeypatch.setattr(J.shutil, "which", lambda name, *a, **k: "/nonexistent/bin/java")
    with pytest.raises(M.JavaNotFoundError, match="does not start"):
        M.caption_metrics(REFERENCES, CANDIDATES, metrics="METEOR")


def fake_java(monkeypatch, tmp_path, script: str) -> None:
    """Put a ``java`` shell script first on PATH and forget earlier probes."""
    path = tmp_path / "bin" / "java"
    path.parent.mkdir()
    path.write_text("#!/bin/sh\n" + script + "\n")
    path.chmod(0o755)
    monkeypatch.setenv("PATH", f"{path.parent}{os.pathsep}{os.environ.get('PATH', '')}")
    monkeypatch.setattr(J, "JAVA_PROBES", {})


@pytest.mark.parametrize("script, message", [
    ("exec sleep 30", r"-version` did not finish within 1.0 s"),
    ("echo 'Error: broken JVM' >&2; exit 3", r"-version` failed \(exit 3\): Error: broken JVM"),
])
def test_broken_or_hanging_java_is_detected_once_per_process(monkeypatch, tmp_path, script, message):
    fake_java(monkeypatch, tmp_path, script)
    monkeypatch.setattr(J, "JAVA_PROBE_TIMEOUT", 1.0)
    with pytest.raises(M.JavaNotFoundError, match=message):
        M.caption_metrics(REFERENCES, CANDIDATES, metrics="METEOR")
    started = time.monotonic()
    with pytest.raises(M.JavaNotFoundError, match=message):  # cached: no second probe
        M.caption_metrics(REFERENCES, CANDIDATES, metrics="METEOR")
    with pytest.warns(UserWarning, match="simple_tokenize"):
        M.caption_metrics(REFERENCES, CANDIDATES, metrics="BLEU-4")
    assert time.monotonic() - started < 0.5


def test_java_runs_are_killed_after_the_timeout(monkeypatch, tmp_path):
    # Answers the probe, then hangs like a stuck METEOR or PTBTokenizer would.
    fake_java(monkeypatch, tmp_path, '[ "$1" = -version ] && exit 0\nexec sleep 30')
    started = time.monotonic()
    with pytest.raises(M.MetricTimeoutError, match="METEOR did not finish within 0.5 s; killed"):
        M.caption_metrics(REFERENCES, CANDIDATES, metrics="METEOR", tokenizer="simple", timeout=0.5)
    with pytest.raises(M.MetricTimeoutError, match="PTB tokenisation did not finish within 0.5 s"):
        M.caption_metrics(REFERENCES, CANDIDATES, metrics="BLEU-4", tokenizer="ptb", timeout=0.5)
    assert time.monotonic() - started < 5


def test_java_that_fails_or_prints_nonsense(monkeypatch, tmp_path):
    fake_java(monkeypatch, tmp_path, '[ "$1" = -version ] && exit 0\necho "Segment 1 score: 0.5"')
    with pytest.raises(M.MetricProcessError, match="METEOR answered 1 lines to 10 SCORE and 1 EVAL lines, not 21"):
        M.caption_metrics(REFERENCES, CANDIDATES, metrics="METEOR", tokenizer="simple")
    with pytest.raises(M.MetricProcessError, match="returned 1 lines for 47 captions"):
        M.caption_metrics(REFERENCES, CANDIDATES, metrics="BLEU-4", tokenizer="ptb")
    (tmp_path / "bin" / "java").write_text('#!/bin/sh\n[ "$1" = -version ] && exit 0\necho oops >&2; exit 1\n')
    with pytest.raises(M.MetricProcessError, match=r"METEOR failed \(exit 1\): oops"):
        M.caption_metrics(REFERENCES, CANDIDATES, metrics="METEOR", tokenizer="simple")


@pytest.mark.parametrize("score, evaluate, message", [
    ("echo 'Error: specify hypothesis and at least one reference'", ":", "answered a SCORE line with 'Error: spec"),
    ("echo 1.0 2.0", "echo 0.5", "METEOR answered 12 lines to 10 SCORE and 2 EVAL lines, not 22"),
    ("echo 1.0 2.0", "for k in 1 2 3 4 5 6; do echo oops; done", "METEOR printed a score that is not a number"),
])
def test_meteor_answering_nonsense_to_the_stdio_protocol(monkeypatch, tmp_path, score, evaluate, message):
    # A METEOR that runs `score` for each SCORE line and `evaluate` for each EVAL line; two
    # corpora of 5 captions: 10 SCORE lines, then 2 EVAL lines that want 5 + 1 answers each.
    # It answers as it reads, so these also exercise the dialogue of run_java.
    fake_java(monkeypatch, tmp_path, '[ "$1" = -version ] && exit 0\n'
              f'while read -r l; do case "$l" in SCORE*) {score};; EVAL*) {evaluate};; esac; done')
    with pytest.raises(M.MetricProcessError, match=message):
        M.caption_metrics_many({"a": CORPORA["half"], "b": CORPORA["half"]}, metrics="METEOR", tokenizer="simple")


def test_meteor_hanging_after_the_statistics_is_killed(monkeypatch, tmp_path):
    fake_java(monkeypatch, tmp_path, '[ "$1" = -version ] && exit 0\n'
              'while read -r l; do case "$l" in SCORE*) echo 1.0 2.0;; EVAL*) exec sleep 30;; esac; done')
    started = time.monotonic()
    with pytest.raises(M.MetricTimeoutError, match="METEOR did not finish within 0.5 s; killed"):
        M.caption_metrics_many({"a": CORPORA["half"]}, metrics="METEOR", tokenizer="simple", timeout=0.5)
    assert time.monotonic() - started < 5


# ---------------------------------------------------------------------------------------
# Input validation (no Java reached)
# ---------------------------------------------------------------------------------------


def test_mismatched_keys_raise_with_the_missing_ids():
    cands = dict(CANDIDATES)
    del cands["room_03"]
    cands["room_99"] = "a garage"
    with pytest.raises(ValueError, match=r"without a candidate: 'room_03'.*without references: 'room_99'"):
        M.caption_metrics(REFERENCES, cands)


@pytest.mark.parametrize(
    "refs, cands, kwargs, message",
    [
        ({"a": []}, {"a": "x"}, {}, "at least one reference"),
        ({"a": "a room"}, {"a": "x"}, {}, "list of strings"),
        ({"a": ["a room", 3]}, {"a": "x"}, {}, "non-strings"),
        ({"a": ["a room"]}, {"a": ["x"]}, {}, "must be a string"),
        ({}, {}, {}, "references is empty"),
        ({"a": ["a room"]}, {}, {}, "candidates is empty"),
        ({"a": ["a room"]}, {"a": "x"}, {"metrics": ("BLEU-5",)}, "unknown metric"),
        ({"a": ["a room"]}, {"a": "x"}, {"metrics": ()}, "metrics is empty"),
        ({"a": ["a room"]}, {"a": "x"}, {"tokenizer": "nltk"}, "tokenizer must be"),
    ],
)
def test_invalid_inputs(refs, cands, kwargs, message):
    with pytest.raises(ValueError, match=message):
        M.caption_metrics(refs, cands, **kwargs)


@pytest.mark.parametrize("refs", [{"a": ["", " \n "], "b": ["|||"]}, {"a": ["..."], "b": ["!", ""]}])
def test_cider_with_only_empty_references_is_a_clear_error(refs):
    cands = {"a": "a room", "b": "a bed"}
    with pytest.raises(ValueError, match="CIDEr needs at least one non-empty reference"):
        M.caption_metrics(refs, cands, metrics="CIDEr", tokenizer="simple")
    # The other pure-Python metrics just score 0.
    assert M.caption_metrics(refs, cands, metrics="ROUGE_L", tokenizer="simple") == {"ROUGE_L": 0.0}


def test_single_image_cider_is_zero_and_warns():
    with pytest.warns(UserWarning, match="single image"):
        scores = M.caption_metrics({"a": REFERENCES["room_00"]}, {"a": CANDIDATES["room_00"]},
                                   metrics="CIDEr", tokenizer="simple")
    assert scores == {"CIDEr": 0.0}


@pytest.mark.parametrize("hang_in_probe", [False, True])
def test_a_hanging_javas_children_are_killed_too(monkeypatch, tmp_path, hang_in_probe):
    # A java that starts a child (as a launcher script or a JVM helper would), then hangs.
    pids = tmp_path / "child.pid"
    hang = f'sleep 30 & echo $! > {pids}; wait'
    script = hang if hang_in_probe else f'[ "$1" = -version ] && exit 0\n{hang}'
    fake_java(monkeypatch, tmp_path, script)
    monkeypatch.setattr(J, "JAVA_PROBE_TIMEOUT", 1.0)
    started = time.monotonic()
    error = M.JavaNotFoundError if hang_in_probe else M.MetricTimeoutError
    with pytest.raises(error, match="did not finish within"):
        M.caption_metrics(REFERENCES, CANDIDATES, metrics="METEOR", tokenizer="simple", timeout=0.5)
    assert time.monotonic() - started < 5
    child = int(pids.read_text())
    for _ in range(50):
        try:
            os.kill(child, 0)
            with open(f"/proc/{child}/stat") as stat:  # a killed child not reaped yet is a zombie: gone too
                if stat.read().split()[2] == "Z":
                    break
        except (ProcessLookupError, FileNotFoundError):
            break
        time.sleep(0.1)
    else:
        pytest.fail(f"java's child {child} is still running")
