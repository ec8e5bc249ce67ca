"""Run one property under Hypothesis and turn the outcome into a :class:`ConformanceReport`.

The property's body is an ordinary function of the drawn arguments that raises
:class:`PropertyViolation` (an ``AssertionError``) when the property does not hold. The search
uses the currently loaded Hypothesis profile (``ci``, ``dev``, ``thorough``, ...) unless a
``settings`` object is passed, always without the example database (checks are generated
functions, so their database keys would collide), without a deadline and without the explain
phase.
"""

from __future__ import annotations

import re
import secrets
import unittest
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import hypothesis
import numpy as np
from hypothesis import errors as hypothesis_errors
from hypothesis import strategies as st

from ephemeral.testing.report import ConformanceReport, Verdict

__all__ = ["PropertyViolation", "format_arguments", "run_search"]

_BLOB = re.compile(r"@reproduce_failure\([^)]*\)")


class PropertyViolation(AssertionError):
    """A property does not hold for one input; the message states the violated inequality."""


def format_arguments(arguments: Mapping[str, Any]) -> str:
    """One ``name = value`` line per argument, arrays (also inside tuples, lists and dicts) as
    nested lists at full precision.

    Examples
    --------
    >>> print(format_arguments({"d": 2.5, "u": np.array([1.0, 0.0, 0.0])}))
    d = 2.5
    u = [1.0, 0.0, 0.0]
    """
    return "\n".join(f"{name} = {_show(value)}" for name, value in arguments.items())


def _show(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return repr(value.tolist())
    if isinstance(value, tuple):
        inner = ", ".join(_show(v) for v in value)
        return f"({inner},)" if len(value) == 1 else f"({inner})"
    if isinstance(value, list):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k!r}: {_show(v)}" for k, v in value.items()) + "}"
    return repr(value)


def _first(exc: BaseException) -> BaseException:
    while isinstance(exc, BaseExceptionGroup) and exc.exceptions:
        exc = exc.exceptions[0]
    return exc


def _notes(exc: BaseException) -> str:
    return "\n".join(getattr(exc, "__notes__", []))


def run_search(
    name: str,
    statement: str,
    subject: str,
    body: Callable[..., None],
    strategies: Mapping[str, st.SearchStrategy[Any]],
    *,
    settings: hypothesis.settings | None = None,
    seed: int | None = None,
    examples: Sequence[Mapping[str, Any]] = (),
) -> ConformanceReport:
    """Search for a counterexample of ``body`` over ``strategies``; never raises on failure.

    Parameters
    ----------
    name, statement, subject
        Property name, its one-sentence statement, and what is checked (for the report).
    body : callable
        ``body(**drawn)``; raises :class:`PropertyViolation` when the property fails. Any
        other exception gives the verdict ``"error"`` (after shrinking, like a failure).
    strategies : mapping of str to SearchStrategy
        One strategy per argument of ``body``.
    settings : hypothesis.settings, optional
        Search settings; default: the currently loaded profile.
    seed : int, optional
        Seed of the search (ignored when the settings derandomize). Default: a fresh one,
        recorded in the report.
    examples : sequence of mappings
        Explicit inputs run before the search (Hypothesis's ``@example``), e.g. a known
        counterexample.

    Returns
    -------
    ConformanceReport
    """
    base = settings if settings is not None else hypothesis.settings()
    # the explain phase only annotates the printed example, at the cost of many more runs
    phases = tuple(p for p in base.phases if p is not hypothesis.Phase.explain)
    run_settings = hypothesis.settings(
        base, database=None, deadline=None, print_blob=True, report_multiple_bugs=False,
        phases=phases,
    )
    used_seed = None if run_settings.derandomize else (
        secrets.randbits(32) if seed is None else int(seed)
    )
    last: dict[str, Any] = {}
    calls = [0]

    def test(**drawn: Any) -> None:
        last.clear()
        last.update(drawn)
        calls[0] += 1
        body(**drawn)

    test.__name__ = test.__qualname__ = name
    wrapped = hypothesis.given(**strategies)(test)
    for ex in reversed(list(examples)):
        wrapped = hypothesis.example(**ex)(wrapped)
    wrapped = run_settings(wrapped)
    if used_seed is not None:
        wrapped = hypothesis.seed(used_seed)(wrapped)

    def report(
        verdict: Verdict, message: str, exc: BaseException | None = None
    ) -> ConformanceReport:
        blob = None
        if exc is not None:
            found = _BLOB.search(_notes(exc))
            blob = found.group(0) if found else None
        return ConformanceReport(
            property=name,
            subject=subject,
            verdict=verdict,
            statement=statement,
            counterexample=format_arguments(last) if verdict != "pass" and last else None,
            message=message,
            seed=used_seed,
            reproduce=blob,
            n_examples=calls[0],
        )

    try:
        wrapped()
    except unittest.SkipTest:
        return report("pass", "no examples were run (the settings allow none)")
    except BaseException as raised:
        exc = _first(raised)
        if isinstance(exc, KeyboardInterrupt | SystemExit):
            raise
        if isinstance(exc, hypothesis_errors.Unsatisfiable | hypothesis_errors.FailedHealthCheck):
            return report("error", f"the search could not run: {exc}")
        if isinstance(exc, AssertionError):
            return report("fail", str(exc) or "assertion failed", exc)
        return report("error", f"the subject raised {type(exc).__name__}: {exc}", exc)
    return report("pass", f"no counterexample in {calls[0]} examples")
