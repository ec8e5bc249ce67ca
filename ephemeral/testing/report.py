"""Reports of conformance checks: what was checked, the verdict, and how to replay it.

A check never only raises: it returns a :class:`ConformanceReport` (one property) or a
:class:`SuiteReport` (several), which print as a short readable text. :func:`assert_conforms`
turns a failing report into a :class:`ConformanceError` carrying it, in the manner of
``numpy.testing.assert_allclose``.
"""

from __future__ import annotations

import builtins
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Final, Literal

from ephemeral.choices import check_choice, choices

__all__ = [
    "VERDICTS",
    "ConformanceError",
    "ConformanceReport",
    "SuiteReport",
    "Verdict",
    "assert_conforms",
]

#: ``"pass"``: no counterexample found; ``"fail"``: the property was violated;
#: ``"error"``: the subject raised an unexpected exception, or the check could not run.
#: A conformance check's outcome.
Verdict = Literal["pass", "fail", "error"]
VERDICTS: Final = choices(Verdict)


@dataclass(frozen=True)
class ConformanceReport:
    """The outcome of one property checked on one subject.

    Attributes
    ----------
    property : str
        Name of the property (stable; e.g. ``"linear_exactness"``).
    subject : str
        What was checked (the predictor's class, the policy and the predictor behind it).
    verdict : {"pass", "fail", "error"}
        See :data:`VERDICTS`.
    statement : str
        The property in one sentence, with the seed's section or equation where one applies.
    counterexample : str or None
        The smallest failing input found (after shrinking), one ``name = value`` per line;
        None when the verdict is ``"pass"`` or the check is not a search.
    message : str
        What went wrong (the violated inequality with its numbers), or a summary of a pass.
    seed : int or None
        Hypothesis seed of the search; pass it back as ``seed=`` to rerun the same search
        (in an interpreter that has imported the same modules: Hypothesis also draws on the
        literal constants of loaded code).
        None when the loaded profile is derandomized (the search is then the same on every
        run) or the check is a fixed-seed statistical test without a known integer seed.
    reproduce : str or None
        The ``@reproduce_failure(...)`` decorator Hypothesis printed for the failing example,
        which replays it exactly on the same Hypothesis version.
    n_examples : int or None
        Examples run (searches), or Monte Carlo runs (statistical checks).
    """

    property: str
    subject: str
    verdict: Verdict
    statement: str = ""
    counterexample: str | None = None
    message: str = ""
    seed: int | None = None
    reproduce: str | None = None
    n_examples: int | None = None

    def __post_init__(self) -> None:
        check_choice("verdict", self.verdict, Verdict)
        if not self.property:
            raise ValueError("property must be a non-empty name")

    @builtins.property
    def passed(self) -> bool:
        """True when the verdict is ``"pass"``."""
        return self.verdict == "pass"

    def __str__(self) -> str:
        lines = [f"{self.property} [{self.verdict.upper()}] {self.subject}"]
        if self.statement:
            lines.append(f"  property: {self.statement}")
        if self.message:
            lines.extend("  " + line for line in self.message.splitlines())
        if self.counterexample is not None:
            lines.append("  counterexample:")
            lines.extend("    " + line for line in self.counterexample.splitlines())
        if self.seed is not None:
            lines.append(f"  replay: seed={self.seed}")
        if self.reproduce is not None:
            lines.append(f"  replay exactly: {self.reproduce}")
        return "\n".join(lines)


@dataclass(frozen=True)
class SuiteReport:
    """Several :class:`ConformanceReport` of one subject, in the order they were run.

    Iterating gives the reports; ``suite["linear_exactness"]`` picks one by property name.
    """

    subject: str
    reports: tuple[ConformanceReport, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        names = [r.property for r in self.reports]
        if len(set(names)) != len(names):
            raise ValueError(f"property names must be unique within a suite, got {names}")

    @property
    def passed(self) -> bool:
        """True when every report passed."""
        return all(r.passed for r in self.reports)

    @property
    def failures(self) -> tuple[ConformanceReport, ...]:
        """The reports whose verdict is not ``"pass"``."""
        return tuple(r for r in self.reports if not r.passed)

    def __iter__(self) -> Iterator[ConformanceReport]:
        return iter(self.reports)

    def __len__(self) -> int:
        return len(self.reports)

    def __getitem__(self, name: str) -> ConformanceReport:
        for r in self.reports:
            if r.property == name:
                return r
        raise KeyError(f"no property {name!r} in this suite; it has "
                       f"{', '.join(r.property for r in self.reports)}")

    def __str__(self) -> str:
        n_pass = sum(r.passed for r in self.reports)
        head = f"{self.subject}: {n_pass} of {len(self.reports)} properties pass"
        return "\n".join([head, *(str(r) for r in self.reports)])


class ConformanceError(AssertionError):
    """A conformance check did not pass; ``report`` holds the full report.

    One error carries every failing property (``failures``, in the order they were run),
    and a property that checks several rules (``rejects_bad_input``) names every rule it
    found broken in its message, one line each.

    Attributes
    ----------
    report : ConformanceReport or SuiteReport
        What the check returned.
    failures : tuple of ConformanceReport
        The reports whose verdict is not ``"pass"``.
    """

    def __init__(self, report: ConformanceReport | SuiteReport) -> None:
        self.report = report
        self.failures = (
            report.failures if isinstance(report, SuiteReport)
            else tuple(r for r in (report,) if not r.passed)
        )  # fmt: skip
        if isinstance(report, SuiteReport):
            text = "\n".join(
                [f"{report.subject}: {len(report.failures)} of {len(report)} properties "
                 "do not pass", *(str(r) for r in report.failures)]
            )
        else:
            text = str(report)
        super().__init__(text)


def assert_conforms(report: ConformanceReport | SuiteReport | Sequence[ConformanceReport]) -> None:
    """Raise :class:`ConformanceError` unless every property of ``report`` passed.

    Parameters
    ----------
    report : ConformanceReport, SuiteReport or sequence of ConformanceReport
        What a check returned.

    Raises
    ------
    ConformanceError
        With every failing report (property, verdict, counterexample, seed and replay blob)
        as its message, all at once. In pytest the traceback stops at the caller: this
        function's frame is hidden (``__tracebackhide__``), so its source is not printed.
    TypeError
        For anything that is not a report.

    Examples
    --------
    >>> assert_conforms(ConformanceReport("demo", "a subject", "pass"))
    >>> try:
    ...     assert_conforms(ConformanceReport("demo", "a subject", "fail", message="x > 1"))
    ... except ConformanceError as err:
    ...     print(err)
    demo [FAIL] a subject
      x > 1
    """
    __tracebackhide__ = True  # pytest: show the report, not this function's source
    if isinstance(report, ConformanceReport | SuiteReport):
        target = report
    elif isinstance(report, Sequence) and all(isinstance(r, ConformanceReport) for r in report):
        target = SuiteReport("reports", tuple(report))
    else:
        raise TypeError(f"expected a ConformanceReport or SuiteReport, got {type(report).__name__}")
    if not target.passed:
        raise ConformanceError(target)
