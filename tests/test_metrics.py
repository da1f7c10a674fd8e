"""Tests for esd_lib.metrics (and the Java helpers under it: java_helpers, helper_process).

The Java-backed checks (PTB, METEOR) share module-scoped fixtures so that the whole file
starts METEOR only twice (ours once, pycocoevalcap's once for the comparison).  The
process plumbing (watchdog, kill, restart, exit) is tested with a tiny fake Python
server instead of Java, which takes milliseconds.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
import time

import pytest

from esd_lib.evaluation import helper_process as H
from esd_lib.evaluation import java as J
from esd_lib.evaluation import caption_metrics as M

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

java = pytest.mark.skipif(shutil.which("java") is None, reason="needs Java")


# ---------------------------------------------------------------------------------------
# Against pycocoevalcap itself
# ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ours():
    return M.caption_metrics(REFERENCES, CANDIDATES, tokenizer="ptb")


@pytest.fixture(scope="module")
def upstream_tokens():
    from pycocoevalcap.tokenizer.ptbtokenizer import PTBTokenizer

    tok = PTBTokenizer()
    gts = tok.tokenize({k: [{"caption": c} for c in v] for k, v in REFERENCES.items()})
    res = tok.tokenize({k: [{"caption": c}] for k, c in CANDIDATES.items()})
    return gts, res


@java
def test_matches_pycocoevalcap_scorers(ours, upstream_tokens):
    from pycocoevalcap.bleu.bleu import Bleu
    from pycocoevalcap.cider.cider import Cider
    from pycocoevalcap.meteor.meteor import Meteor
    from pycocoevalcap.rouge.rouge import Rouge

    gts, res = upstream_tokens
    bleu, _ = Bleu(4).compute_score(gts, res, verbose=0)
    meteor = Meteor()
    try:
        meteor_value, _ = meteor.compute_score(gts, res)
    finally:
        del meteor  # its __del__ kills its Java process
    expected = {"BLEU-1": bleu[0], "BLEU-2": bleu[1], "BLEU-3": bleu[2], "BLEU-4": bleu[3],
                "METEOR": meteor_value, "ROUGE_L": Rouge().compute_score(gts, res)[0],
                "CIDEr": Cider().compute_score(gts, res)[0]}

    assert list(ours) == list(M.ALL_METRICS)
    assert all(type(v) is float for v in ours.values())
    for name, value in expected.items():
        tol = 1e-6 if name == "METEOR" else 1e-9
        assert ours[name] == pytest.approx(value, abs=tol), name
    assert 0.1 < ours["METEOR"] < 1 and ours["CIDEr"] > 0.1  # a real corpus, not all zeros


@java
def test_ptb_tokenize_and_simple_tokenize_match_the_package(upstream_tokens):
    gts, res = upstream_tokens
    assert M.ptb_tokenize(REFERENCES) == gts
    # The pure-Python fallback agrees with PTB on this corpus ...
    assert {k: [M.simple_tokenize(c) for c in v] for k, v in REFERENCES.items()} == gts
    assert {k: [M.simple_tokenize(c)] for k, c in CANDIDATES.items()} == res
    # ... and on harder punctuation.
    tricky = ["A Living-room, with a \"couch\" (and) TV.", "It's a t-shirt; don't touch... 50% & 3.5!",
              "can't won't o'clock we're I'm", "a room: two chairs -- a lamp [x] {y}?", "the dogs' bed"]
    assert [M.simple_tokenize(s) for s in tricky] == M.ptb_tokenize({0: tricky})[0]


@java
def test_newlines_and_separators_do_not_desync_meteor(ours):
    pid_before = J._METEOR.pid
    dirty_refs = {k: [v[0].replace(" a ", " a\n", 1), v[1] + " ||| extra", *v[2:]] for k, v in REFERENCES.items()}
    dirty_cands = {k: c.replace(" with ", " |||with\r\n ") for k, c in CANDIDATES.items()}
    clean_refs = {k: [M.sanitise_caption(c) for c in v] for k, v in dirty_refs.items()}
    clean_cands = {k: M.sanitise_caption(c) for k, c in dirty_cands.items()}
    assert "\n" not in clean_cands["room_00"] and "|||" not in clean_refs["room_00"][1]

    wanted = ("BLEU-4", "METEOR", "CIDEr")
    dirty = M.caption_metrics(dirty_refs, dirty_cands, metrics=wanted)
    clean = M.caption_metrics(clean_refs, clean_cands, metrics=wanted)
    assert dirty == clean
    # The protocol is still in step afterwards: the original corpus scores as before.
    assert M.caption_metrics(REFERENCES, CANDIDATES, metrics="METEOR")["METEOR"] == ours["METEOR"]
    # meteor_score sanitises too, for callers who skip caption_metrics.
    gts = {k: v for k, v in dirty_refs.items()}
    res = {k: [c] for k, c in dirty_cands.items()}
    clean_res = {k: [c] for k, c in clean_cands.items()}
    assert M.meteor_score(gts, res) == M.meteor_score(clean_refs, clean_res)
    # ... all through one reused Java process.
    assert J._METEOR.pid == pid_before is not None


@java
def test_perfect_candidate_scores_bleu_1_near_one():
    perfect = {k: v[0] for k, v in REFERENCES.items()}
    scores = M.caption_metrics(REFERENCES, perfect, metrics=("BLEU-1", "BLEU-4", "ROUGE_L"))
    assert scores["BLEU-1"] == pytest.approx(1.0, abs=1e-6)
    assert scores["BLEU-4"] == pytest.approx(1.0, abs=1e-6)
    assert scores["ROUGE_L"] > 0.9


# ---------------------------------------------------------------------------------------
# Without Java
# ---------------------------------------------------------------------------------------

PYTHON_ONLY = ("BLEU-1", "BLEU-2", "BLEU-3", "BLEU-4", "ROUGE_L", "CIDEr")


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
    monkeypatch.setattr(J.shutil, "which", lambda name, *a, **k: "/nonexistent/bin/java")
    with pytest.raises(M.JavaNotFoundError, match="does not start"):
        M.caption_metrics(REFERENCES, CANDIDATES, metrics="METEOR")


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
        ({}, {}, {}, "empty"),
        ({"a": ["a room"]}, {"a": "x"}, {"metrics": ("BLEU-5",)}, "unknown metric"),
        ({"a": ["a room"]}, {"a": "x"}, {"metrics": ()}, "metrics is empty"),
        ({"a": ["a room"]}, {"a": "x"}, {"tokenizer": "nltk"}, "tokenizer must be"),
    ],
)
def test_invalid_inputs(refs, cands, kwargs, message):
    with pytest.raises(ValueError, match=message):
        M.caption_metrics(refs, cands, **kwargs)


def test_single_image_cider_is_zero_and_warns():
    with pytest.warns(UserWarning, match="single image"):
        scores = M.caption_metrics({"a": REFERENCES["room_00"]}, {"a": CANDIDATES["room_00"]},
                                   metrics="CIDEr", tokenizer="simple")
    assert scores == {"CIDEr": 0.0}


# ---------------------------------------------------------------------------------------
# Process plumbing, with a fake line server instead of Java
# ---------------------------------------------------------------------------------------

FAKE_SERVER = textwrap.dedent("""
    import sys, time
    for line in sys.stdin:
        cmd = line.strip()
        if cmd == "hang":
            time.sleep(600)
        elif cmd == "die":
            sys.exit(3)
        print(cmd.upper(), flush=True)
""")


def _fake_factory():
    return H._LineProcess([sys.executable, "-c", FAKE_SERVER], name="fake")


def _ask(text, timeout=10.0):
    def exchange(proc):
        proc.send(text, timeout)
        return proc.readline(timeout)
    return exchange


def test_shared_process_is_reused_killed_on_timeout_and_restarted():
    shared = H._SharedProcess(_fake_factory)
    try:
        assert shared.run(_ask("hello")) == "HELLO"
        first = shared.pid
        assert shared.run(_ask("again")) == "AGAIN" and shared.pid == first  # reused

        started = time.monotonic()
        with pytest.raises(M.MetricTimeoutError, match="did not answer within 0.5 s"):
            shared.run(_ask("hang", timeout=0.5))
        assert time.monotonic() - started < 5
        assert shared.pid is None  # killed and forgotten; the lock was released:
        assert shared.run(_ask("back")) == "BACK" and shared.pid not in (None, first)

        with pytest.raises(M.MetricProcessError, match="exit code 3"):
            shared.run(_ask("die"))
        assert shared.run(_ask("fine")) == "FINE"
    finally:
        shared.close()
    assert shared.pid is None


def test_interpreter_exits_promptly_with_a_live_and_a_stuck_process():
    # A live helper, plus another thread stuck mid-exchange holding the lock: atexit must
    # still kill both and let the interpreter leave within seconds.
    script = textwrap.dedent(f"""
        import sys, threading, time
        from esd_lib.evaluation import helper_process as H
        FAKE_SERVER = {FAKE_SERVER!r}
        factory = lambda: H._LineProcess([sys.executable, "-c", FAKE_SERVER], name="fake")
        live, stuck = H._SharedProcess(factory), H._SharedProcess(factory)

        def ask(text, timeout):
            def exchange(proc):
                proc.send(text, timeout)
                return proc.readline(timeout)
            return exchange

        assert live.run(ask("hi", 10)) == "HI"
        threading.Thread(target=stuck.run, args=(ask("hang", 300),), daemon=True).start()
        time.sleep(1.0)
        print(live.pid, stuck._proc._proc.pid, flush=True)
    """)
    started = time.monotonic()
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert time.monotonic() - started < 30
    for pid in map(int, run.stdout.split()):  # both children are gone
        assert not _running(pid)


def _running(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie (Linux /proc; elsewhere assume gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False
