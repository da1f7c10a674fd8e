"""The kit's lexicon: caption words and nouns, class names <-> caption nouns, structural classes,
label terms.

Everything that reads or writes a description in words uses this one table: the reference
captions (:mod:`esd_lib.annotations.references` names each class by :data:`COCO_NAMES`), the
describers' vocabulary (:func:`tokenize`), the score (:mod:`esd_lib.scoring.matching` matches the
:func:`caption_nouns` of a description with the :func:`label_term` of each detected class that
:func:`object_classes` counts), the agent's bag of words and the perception figures
(:func:`noun_classes`). It is a top-level module placed right after :mod:`esd_lib.config` in the
data flow: it needs the class table of :mod:`esd_lib.sim.classes` and the score's reading of
structural classes (:class:`esd_lib.config.ScoreConfig`), so it cannot live in ``core`` (below
``sim``), and every stage that reads it (annotations, describers, scoring, agent, evaluation)
comes after it, so none of them has to import another stage for words.

The paper extracts "all appeared noun words" of the description, W(U(I)), to match them with
the detected object labels. A part-of-speech tagger (NLTK) needs data downloads that no PyPI
package ships, so this module uses a fixed lexicon instead: COCO categories and their usual
synonyms, AI2-THOR object-type words and common household nouns. A caption from a COCO-style
captioner ("a living room with a couch and a tv") only names things, so a lexicon covers it.

Conventions:

* :func:`tokenize` lower-cases, drops possessive "'s", joins other apostrophes ("don't" ->
  "dont") and splits on anything that is not a letter or digit ("tv-stand" -> "tv", "stand").
* :func:`caption_nouns` returns lexicon nouns (multi-word nouns as one string, "dining table")
  in order of first appearance, **duplicates removed** (W(U(I)) is a set in the paper).
* :func:`caption_noun_words` splits those nouns into words ("dining table" -> "dining",
  "table"), deduplicated: the score matches WORDS ("all appeared words in the category labels").
* Room names (kitchen, living room, ...) are not object nouns: the detector never reports a
  room, so they could only stay unmatched and would penalise every caption that names its room
  (the captioner's most common form). They are in :data:`SCENE_NOUNS`; ``include_scene=True``
  keeps them.
"""
from __future__ import annotations

import re
from functools import lru_cache

from esd_lib.config import ScoreConfig
from esd_lib.sim.classes import CLASS_ID, CLASS_NAMES, OPENINGS, SHELL, STRUCTURAL

# ----------------------------------------------------------------------------- lexicon
#: COCO's 80 categories and the synonyms captions use for them.
COCO_NOUNS: tuple[str, ...] = (
    "person", "man", "woman", "boy", "girl", "child", "kid", "baby", "people",
    "bicycle", "bike", "car", "motorcycle", "airplane", "bus", "train", "truck", "boat",
    "traffic light", "fire hydrant", "stop sign", "parking meter", "bench", "bird", "cat", "dog",
    "horse", "sheep", "cow", "elephant", "bear", "zebra", "giraffe", "backpack", "umbrella",
    "handbag", "purse", "suitcase", "frisbee", "kite", "skateboard", "surfboard",
    "bottle", "wine glass", "glass", "cup", "mug", "fork", "knife", "spoon", "bowl", "banana",
    "apple", "sandwich", "orange", "broccoli", "carrot", "hot dog", "pizza", "donut", "cake",
    "chair", "couch", "sofa", "potted plant", "plant", "bed", "dining table", "table", "toilet",
    "tv", "television", "laptop", "computer", "mouse", "remote", "remote control", "keyboard",
    "cell phone", "phone", "microwave", "oven", "toaster", "sink", "refrigerator", "fridge",
    "book", "clock", "vase", "scissors", "teddy bear", "hair drier", "hair dryer", "toothbrush",
)

#: Words of AI2-THOR object types (the kit's detector vocabulary) as captions write them.
THOR_NOUNS: tuple[str, ...] = (
    "stove", "stove burner", "burner", "stovetop", "counter", "countertop", "counter top",
    "cabinet", "cupboard", "coffee machine", "coffee maker", "kettle", "stool", "garbage can",
    "trash can", "armchair", "arm chair", "tv stand", "coffee table", "side table", "end table",
    "floor lamp", "desk lamp", "lamp", "houseplant", "house plant", "shelf", "bookshelf",
    "ottoman", "pillow", "dresser", "desk", "alarm clock", "bathtub", "tub", "shower",
    "shower curtain", "curtain", "towel", "toilet paper", "soap", "soap bottle", "nightstand",
    "night stand", "mirror", "painting", "picture", "window", "door", "wall", "floor", "ceiling",
    "light switch",
)

#: Other household nouns that captions of indoor scenes use.
HOUSEHOLD_NOUNS: tuple[str, ...] = (
    "rug", "carpet", "mat", "bath mat", "fireplace", "fan", "ceiling fan", "blanket", "sheet",
    "cushion", "drawer", "closet", "wardrobe", "bookcase", "dishwasher", "freezer", "faucet",
    "pot", "pan", "plate", "dish", "jar", "basket", "box", "bin", "trash bin", "bucket",
    "blender", "cutting board", "bread", "fruit", "vegetable", "egg", "tomato", "potato",
    "lettuce", "flower", "candle", "chandelier", "ceiling light", "light fixture", "poster",
    "frame", "photo", "blinds", "monitor", "speaker", "telephone", "magazine", "newspaper",
    "paper", "headboard", "loveseat", "office chair", "kitchen table", "kitchen island",
    "statue", "sculpture", "radiator", "heater", "vanity", "bath", "toy", "doll",
    "guitar", "piano", "tray", "napkin", "bag", "shoe", "hat", "coat", "jacket", "clothes",
    "sign", "tree", "stairs", "staircase", "railing", "table lamp", "tablecloth",
)

#: Room and scene names: nouns, but not objects (see the module docstring).
SCENE_NOUNS: tuple[str, ...] = (
    "room", "living room", "kitchen", "bathroom", "bedroom", "dining room", "office", "hallway",
    "hall", "house", "home", "apartment", "restroom", "bed room", "lobby", "studio",
)

#: Nouns of the room's structure and the class each names: counted as objects only when the
#: score counts that class (``ScoreConfig.structural``).
STRUCTURAL_NOUNS: dict[str, str] = {"wall": "Wall", "floor": "Floor", "ceiling": "Ceiling", "door": "Door",
                                    "window": "Window"}

#: Nouns that more often modify the next noun ("an orange couch", "a glass table"): skipped
#: when another lexicon noun follows them directly.
MODIFIER_NOUNS: frozenset[str] = frozenset({"orange", "glass", "paper", "kitchen", "bathroom",
                                            "tv", "computer", "coffee", "toilet", "wall", "floor"})

#: Words that introduce the photograph, not an object, when followed by "of" ("a picture of").
META_NOUNS: frozenset[str] = frozenset({"picture", "photo", "image", "photograph", "view", "shot"})

OBJECT_NOUNS: frozenset[str] = frozenset(COCO_NOUNS + THOR_NOUNS + HOUSEHOLD_NOUNS)
ALL_NOUNS: frozenset[str] = OBJECT_NOUNS | frozenset(SCENE_NOUNS)
_MAX_NOUN_LEN = max(len(n.split()) for n in ALL_NOUNS)

#: A fixed English stop-word list (NLTK's English list plus caption fillers), so the
#: bag of words needs no download.
STOP_WORDS: frozenset[str] = frozenset("""
a about above after again against all am an and any are aren arent as at be because been
before being below between both but by can cannot could couldn couldnt did didn didnt do does
doesn doesnt doing don dont down during each few for from further had hadn hadnt has hasn
hasnt have haven havent having he her here hers herself him himself his how i if in into is
isn isnt it its itself just ll me more most mustn my myself no nor not now o of off on once
only or other our ours ourselves out over own re s same shan she should shouldn shouldnt so
some such t than that thats the their theirs them themselves then there theres these they this
those through to too under until up ve very was wasn wasnt we were weren werent what when where
which while who whom why will with won wont would wouldn wouldnt y you your yours yourself
yourselves also there's next near
""".split())

# ----------------------------------------------------------------------------- plurals
#: Irregular plurals and the ones rules get wrong (-ves, -men, ...).
IRREGULAR_PLURALS: dict[str, str] = {
    "shelves": "shelf", "bookshelves": "bookshelf", "knives": "knife", "leaves": "leaf",
    "loaves": "loaf", "halves": "half", "wives": "wife", "lives": "life", "scarves": "scarf",
    "people": "person", "persons": "person", "men": "man", "women": "woman",
    "children": "child", "mice": "mouse", "feet": "foot", "teeth": "tooth",
    "geese": "goose", "dishes": "dish", "potatoes": "potato", "tomatoes": "tomato",
    "benches": "bench", "couches": "couch", "boxes": "box", "glasses": "glass",
    "buses": "bus", "stairs": "stairs", "blinds": "blinds", "scissors": "scissors",
    "clothes": "clothes", "tvs": "tv", "pcs": "pc",  # short words the length rule below skips
}


def _plural_candidates(word: str) -> list[str]:
    """Singular forms a regular English plural ``word`` may have, most likely first."""
    if len(word) <= 3 or word.endswith(("ss", "us", "is")):  # glass, bus, this: not plurals
        return []
    if word.endswith("ies"):
        return [word[:-3] + "y", word[:-1]]  # bodies -> body; cookies -> cookie
    if word.endswith("ves"):
        return [word[:-3] + "f", word[:-3] + "fe", word[:-1]]
    if word.endswith(("ches", "shes", "xes", "zes", "ses", "oes")):
        return [word[:-2], word[:-1]]  # boxes -> box; vases -> vase (lexicon decides)
    if word.endswith("s"):
        return [word[:-1]]
    return []


def singularize(word: str, vocabulary: frozenset[str] | None = None) -> str:
    """Singular of ``word`` when it is a plural of a known noun, else ``word`` unchanged.

    Conservative: a regular rule is applied only if its result is in ``vocabulary`` (default:
    every single word of the lexicon), so "has", "glass" and "this" are left alone while
    "chairs" -> "chair", "shelves" -> "shelf", "boxes" -> "box", "vases" -> "vase".
    """
    vocab = _LEXICON_WORDS if vocabulary is None else vocabulary
    w = word.lower()
    if w in IRREGULAR_PLURALS:
        return IRREGULAR_PLURALS[w]
    if w in vocab:
        return w
    for cand in _plural_candidates(w):
        if cand in vocab:
            return cand
    return w


_LEXICON_WORDS: frozenset[str] = frozenset(w for n in ALL_NOUNS for w in n.split())


# ----------------------------------------------------------------------------- tokens
_POSSESSIVE = re.compile(r"'s\b")
_TOKEN = re.compile(r"[a-z0-9]+")


def require_text(name: str, value) -> str:
    """``value`` when it is a string; TypeError naming the argument otherwise (None, NaN from a
    table's empty cell, a list of words...)."""
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a string, got {value!r} of type {type(value).__name__}")
    return value


def tokenize(caption: str) -> list[str]:
    """Lower-cased word tokens of ``caption`` (list of str, punctuation dropped); TypeError for a non-string."""
    require_text("caption", caption)
    text = _POSSESSIVE.sub("", caption.lower().replace("\u2019", "'")).replace("'", "")
    return _TOKEN.findall(text)


def bag_of_words(caption: str) -> list[str]:
    """Stop-word-free lower-cased tokens, in order, duplicates kept (the policy's input)."""
    return [t for t in tokenize(caption) if t not in STOP_WORDS]


def _dedupe(items) -> list[str]:
    """``items`` without repeats, first occurrence kept (order of appearance)."""
    return list(dict.fromkeys(items))


def caption_nouns(caption: str, include_scene: bool = False) -> list[str]:
    """Object nouns of ``caption`` in order of first appearance, duplicates removed.

    Tokens are singularised, then matched against the lexicon left to right, greedily longest
    first, so "a dining table" gives "dining table" (not "table") and "two chairs and shelves"
    gives ["chair", "shelf"]. A noun of :data:`MODIFIER_NOUNS` directly followed by another
    noun is taken as a modifier ("an orange couch" -> ["couch"]) and "a picture of ..." does
    not yield "picture". Room names are dropped unless ``include_scene``. TypeError for a non-string.
    """
    tokens = [singularize(t) for t in tokenize(require_text("caption", caption))]
    spans: list[str] = []
    i = 0
    while i < len(tokens):
        for size in range(min(_MAX_NOUN_LEN, len(tokens) - i), 0, -1):
            cand = " ".join(tokens[i:i + size])
            if cand in ALL_NOUNS:
                spans.append(cand)
                i += size
                break
        else:
            spans.append("")  # a non-noun token keeps its place so adjacency stays honest
            i += 1
    nouns = []
    for k, noun in enumerate(spans):
        nxt = spans[k + 1] if k + 1 < len(spans) else ""
        if not noun or (noun in MODIFIER_NOUNS and nxt):
            continue
        if noun in META_NOUNS and _followed_by_of(spans, tokens, k):
            continue
        if noun in SCENE_NOUNS and not include_scene:
            continue
        nouns.append(noun)
    return _dedupe(nouns)


def _followed_by_of(spans: list[str], tokens: list[str], k: int) -> bool:
    """Whether span ``k`` (a one-word noun) is directly followed by the token "of"."""
    # Spans of length one map one-to-one to tokens until the first multi-word noun; count
    # the tokens the earlier spans used to find the position after span k.
    pos = sum(len(s.split()) if s else 1 for s in spans[:k + 1])
    return pos < len(tokens) and tokens[pos] == "of"


def caption_noun_words(caption: str, include_scene: bool = False) -> list[str]:
    """Words of the object nouns of ``caption``, deduplicated, in order (W(U(I)) of the paper).

    "a dining table and a table" -> ["dining", "table"].
    """
    return _dedupe(w for noun in caption_nouns(caption, include_scene) for w in noun.split())


# ----------------------------------------------------------------------------- class labels
_CAMEL = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+")


def label_words(label: str, singular: bool = True) -> list[str]:
    """Lower-cased words of a CamelCase class label: "CoffeeTable" -> ["coffee", "table"].

    Acronyms stay together ("TVStand" -> ["tv", "stand"]). With ``singular`` the words are
    singularised like caption nouns ("Curtains" -> ["curtain"]), so both sides of the match
    use the same form. Joined names like "diningtable" are not in GloVe, hence the split.
    """
    words = [w.lower() for w in _CAMEL.findall(require_text("label", label))]
    return [singularize(w) for w in words] if singular else words


# ----------------------------------------------------------------------------- class names <-> nouns
#: COCO-style names of each class, most usual first (singular; plurals are made by rule).
COCO_NAMES: dict[str, tuple[str, ...]] = {
    "Painting": ("picture", "painting"), "Mirror": ("mirror",), "Curtains": ("curtains",),
    "CounterTop": ("counter", "countertop"), "Cabinet": ("cabinet", "cupboard"),
    "Fridge": ("refrigerator", "fridge"), "StoveBurner": ("stove", "stovetop"),
    "Oven": ("oven",), "Sink": ("sink",), "Microwave": ("microwave",),
    "Toaster": ("toaster",), "CoffeeMachine": ("coffee maker", "coffee machine"),
    "DiningTable": ("dining table", "table"), "Chair": ("chair",), "Stool": ("stool",),
    "GarbageCan": ("trash can", "garbage can"), "Kettle": ("kettle",), "Bowl": ("bowl",),
    "Apple": ("apple",), "Sofa": ("couch", "sofa"), "ArmChair": ("armchair", "chair"),
    "Television": ("tv", "television"), "TVStand": ("tv stand",),
    "CoffeeTable": ("coffee table",), "SideTable": ("side table", "end table"),
    "FloorLamp": ("lamp", "floor lamp"), "HousePlant": ("potted plant", "plant"),
    "Shelf": ("shelf", "bookshelf"), "Ottoman": ("ottoman",), "Book": ("books",),
    "Vase": ("vase",), "Laptop": ("laptop",), "Pillow": ("pillow",), "Bed": ("bed",),
    "Dresser": ("dresser",), "Desk": ("desk",), "DeskLamp": ("lamp", "desk lamp"),
    "AlarmClock": ("clock", "alarm clock"), "Toilet": ("toilet",),
    "Bathtub": ("bathtub", "tub"), "ShowerCurtain": ("shower curtain",),
    "Towel": ("towel",), "ToiletPaper": ("toilet paper",), "SoapBottle": ("soap", "soap bottle"),
    "Window": ("window",), "Door": ("door",), "Wall": ("wall",), "Floor": ("floor",),
}

#: Names that depend on the room: a side table by a bed is a nightstand.
CATEGORY_NAMES: dict[str, dict[str, tuple[str, ...]]] = {
    "bedroom": {"SideTable": ("nightstand", "night stand")},
    "kitchen": {"DiningTable": ("kitchen table", "dining table", "table")},
}

#: How captions name each room category.
SCENE_WORDS: dict[str, str] = {
    "kitchen": "kitchen", "living_room": "living room", "bedroom": "bedroom",
    "bathroom": "bathroom",
}


# ----------------------------------------------------------------------------- structural classes, label terms
def object_classes(config: ScoreConfig) -> frozenset[int]:
    """Class ids that count as objects under ``config.structural`` (Void and light switches never)."""
    extra = {"none": set(), "openings": OPENINGS, "all": OPENINGS | SHELL}[config.structural]
    return frozenset(c for c in range(len(CLASS_NAMES)) if c not in STRUCTURAL or c in extra)


def label_term(label: str) -> str:
    """The term of a class label: "CoffeeTable" -> "coffee table"."""
    return " ".join(label_words(label))


@lru_cache(maxsize=1)
def noun_classes() -> dict[str, frozenset[int]]:
    """Caption noun -> the classes it can name: the reference captions' names of each class, the
    class's own label term, and a label's head noun ("table" names every kind of table)."""
    table: dict[str, set[int]] = {}
    for name, names in COCO_NAMES.items():
        term = label_term(name)
        for n in (*names, term, term.split()[-1]):
            table.setdefault(n, set()).add(CLASS_ID[name])
    for per_class in CATEGORY_NAMES.values():
        for name, names in per_class.items():
            for n in names:
                table.setdefault(n, set()).add(CLASS_ID[name])
    for noun, name in STRUCTURAL_NOUNS.items():
        table.setdefault(noun, set()).add(CLASS_ID[name])
    return {n: frozenset(c) for n, c in table.items()}
