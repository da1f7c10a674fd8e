"""The description operator U(I): the Describer interface (interface.py), the kit's describers by
name (registry.py), and one module per model, each with its Describer: Show and Tell
(show_and_tell.py, show_and_tell_training.py), the dense captioner (dense.py), the paragraph model
(paragraph.py) and the optional Hugging Face adapter (hf.py). The models share one text decoder
(decoder.py) and one settings/files helper (files.py)."""
