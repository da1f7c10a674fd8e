"""The registry behind the notebooks' exercises: :func:`check`, :func:`hint` and :func:`judge`.

Each notebook's exercises are registered by their own module, :mod:`esd_lib.app.exercises.ex00`
to :mod:`esd_lib.app.exercises.ex08`, with the decorator :func:`exercise`: what the exercise asks,
its hints (a nudge first, the answer's recipe last) and a judge ``judge(answer, **context) ->
(right, why)``. Notebooks import the registry through :mod:`esd_lib.app.exercises`, which loads
all nine modules. A judge computes the expected answer from the library and the run's own data,
never from a stored number. Nothing here raises on a student's answer: a wrong one, or one that
fails, prints "not yet" with why and the first hint.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["EXERCISES", "AnswerError", "Exercise", "as_float", "as_names", "check", "close_to", "exercise", "hint",
           "judge"]


@dataclass(frozen=True)
class Exercise:
    """One exercise: ``judge(answer, **context) -> (right, why)``; ``hints`` go from a nudge to the answer."""

    id: str
    asks: str
    hints: tuple[str, ...]
    judge: Callable[..., tuple[bool, str]]


EXERCISES: dict[str, Exercise] = {}
_hints_shown: dict[str, int] = {}  # exercise id -> the hint hint() printed last (1 = the first)


class AnswerError(ValueError):
    """An answer of the wrong kind (a string where a set of names is asked); its message is the reply."""


def exercise(eid: str, asks: str, *hints: str):
    """Register the decorated judge as exercise ``eid`` with its hints, the gentlest first."""
    if not hints:
        raise ValueError(f"exercise {eid} needs at least one hint")
    if eid in EXERCISES:
        raise ValueError(f"exercise {eid} is registered twice")

    def register(fn):
        EXERCISES[eid] = Exercise(eid, asks, tuple(hints), fn)
        return fn

    return register


def _unknown(exercise_id) -> str:
    return f"there is no exercise {exercise_id!r} (known: {', '.join(sorted(EXERCISES))})"


def hint(exercise_id: str, level: int | None = None) -> None:
    """Print a hint of the exercise: the next one each call (a nudge first, the answer last), or
    hint number ``level`` (1 = the nudge)."""
    ex = EXERCISES.get(exercise_id)
    if ex is None:
        print(_unknown(exercise_id))
        return
    n = len(ex.hints)
    if level is None:
        level = min(_hints_shown.get(exercise_id, 0) + 1, n)
    elif not isinstance(level, int) or not 1 <= level <= n:
        print(f"{exercise_id} has hints 1 to {n}, not {level!r}")
        return
    _hints_shown[exercise_id] = level
    more = f' (hint("{exercise_id}") for the next)' if level < n else ""
    print(f"{exercise_id} hint {level} of {n}{more}: {ex.hints[level - 1]}")


def judge(exercise_id: str, answer, **context) -> tuple[bool, str]:
    """(right, why) for ``answer``; never raises on a wrong or failing answer."""
    ex = EXERCISES.get(exercise_id)
    if ex is None:
        return False, _unknown(exercise_id)
    if answer is None:
        return False, "no answer yet: replace None with yours"
    try:
        return ex.judge(answer, **context)
    except AnswerError as e:  # the wrong kind of answer: its one-line message says what is expected
        return False, str(e)
    except Exception as e:  # a student's function may fail in any way: say how, do not stop the notebook
        return False, f"checking your answer raised {type(e).__name__}: {e}"


def check(exercise_id: str, answer, **context) -> None:
    """Print "right: ..." or "not yet: ..." (with the first, gentlest hint) for ``answer``."""
    ok, why = judge(exercise_id, answer, **context)
    if ok:
        print(f"{exercise_id} right: {why}")
        return
    ex = EXERCISES.get(exercise_id)
    tip = ""
    if ex is not None:
        more = f' (hint("{exercise_id}") for more)' if len(ex.hints) > 1 else ""
        tip = f"\n     hint{more}: {ex.hints[0]}"
    print(f"{exercise_id} not yet: {why}{tip}")


def close_to(a, b, tol=1e-6) -> bool:
    """Whether two arrays have the same shape and equal values within ``tol``."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and bool(np.allclose(a, b, atol=tol, rtol=tol))


def as_float(x) -> float:
    """A number answer (a Python, NumPy or 0-d torch number) as a float."""
    return float(np.asarray(x, dtype=np.float64))


def as_names(answer, example: str) -> set[str]:
    """A set of names from a set, list or tuple of strings; any other answer (a lone string, whose
    letters would be taken as names) raises :class:`AnswerError` saying what is expected."""
    if isinstance(answer, (set, frozenset, list, tuple)) and all(isinstance(a, str) for a in answer):
        return set(answer)
    raise AnswerError(f"expected a set of names, e.g. {example}, not {type(answer).__name__} {answer!r}")
