"""What the agent's perception models see in a render: the simulated object detector O(I)
(detector.py) and the learned segmenter, the PSPNet stand-in (segmentation.py, with its training
in segmentation_training.py)."""
