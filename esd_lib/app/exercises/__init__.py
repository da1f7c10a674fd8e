"""Checks for the notebooks' exercises: ``check("04.2", answer, **context)`` prints right or not yet.

Every exercise of the notebook series (the numbered list under "Exercises" at the end of each
notebook) is registered by the module of its notebook, ``ex00`` to ``ex08`` here, with its hints
and a judge; :mod:`esd_lib.app.exercises_registry` holds the registry, :func:`check`, :func:`hint`
and :func:`judge`. A judge computes the expected answer from the library and the run's own data
(the ``context`` the notebook passes: its worlds, its policy, its results), never from a stored
number, so a check stays right when the run changes. A wrong answer, or one that raises, prints
"not yet" with why and the first hint; ``hint("NN.k")`` prints the next hint each call, a nudge
first and the answer's recipe last. Nothing raises on a student's answer, so a notebook with its
placeholder answers (``answer = None``) still runs headless. Worked solutions are in
``notebooks/solutions/``; ``tests/test_exercises.py`` runs each through its check.

    from esd_lib.app.exercises import check, hint
    answer = None          # your answer
    check("06.4", answer, worlds=test_worlds, starts=starts["test"])
    hint("06.4")           # a nudge; call again for more
"""
from esd_lib.app.exercises import ex00, ex01, ex02, ex03, ex04, ex05, ex06, ex07, ex08
from esd_lib.app.exercises_registry import EXERCISES, Exercise, check, hint, judge

#: The modules of the notebooks' exercises, in notebook order (importing them registers their exercises).
NOTEBOOK_MODULES = (ex00, ex01, ex02, ex03, ex04, ex05, ex06, ex07, ex08)

__all__ = ["EXERCISES", "NOTEBOOK_MODULES", "Exercise", "check", "hint", "judge"]
