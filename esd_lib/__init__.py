"""ESD kit: *Embodied Scene Description* (Tan et al.), seen and reproduced on a laptop.

The packages follow the data flow, each stage importing only from the stages before it::

    paper, core         the paper's constants; cache files, checkpoints, devices and seeds
    sim                 room -> viewpoints -> renders (procedural rooms, torch ray caster, backends)
    config              the run configuration: every setting of every stage, presets
    lexicon             caption words and nouns, class names <-> nouns, structural classes, label terms
    renders             the render cache: every viewpoint of a room rendered once
    annotations         ground truth made from renders: view contents, reference captions, regions
    describers          descriptions U(I): the Describer interface, Show and Tell, dense, paragraph
    perception          detections O(I) (the simulated detector) and the learned segmenter
    scoring             word vectors, matching -> scores of every viewpoint
    agent               actions, navigation, worlds, demonstrations, the policy, episodes, ESD-v0
    train               imitation learning and REINFORCE
    evaluation          caption metrics and the results table
    app                 plots, spoken instructions, the manual stepper and its widgets
    pipeline, reproduce the notebook series: its worlds and checkpoints, and running it headless
"""
import gymnasium

# No passive env checker on gymnasium.make: it marks its first reset() checked before running it, so a
# failed first reset (reset(seed=-1)) left every later step() raising a TypeError after applying the
# action. ESDEnv checks its own arguments, and tests/agent/test_env.py runs gymnasium's full check_env.
gymnasium.register(id="ESD-v0", entry_point="esd_lib.pipeline:make_env", disable_env_checker=True)
