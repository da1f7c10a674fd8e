"""Ground truth made from renders: what a view shows (contents.py), its reference captions
(references.py), its true regions and reference paragraphs (regions.py), and the captioner's
corpus (corpus.py). The describers are trained on these and measured against them."""
