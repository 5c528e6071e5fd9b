"""Counted cases of the fault suites: each case runs under a deadline, its outcome is
counted (accepted, clean refusal, traceback, hang, bad output) and the counts join the table
that closes the run (:mod:`tests.tally`)."""

import signal
from collections import Counter
from contextlib import contextmanager

import pytest

from mpc_koopman.core.errors import ArgumentError, DimensionError, UnknownNameError
from tests import tally

#: The refusals that count as clean: the project's one-line argument errors.
CLEAN = (ArgumentError, DimensionError, UnknownNameError)
#: Far above any case (all take milliseconds): only a real hang trips it.
HANG_SECONDS = 20


class _Hang(BaseException):
    """Raised by the alarm inside a case that ran past HANG_SECONDS."""


@contextmanager
def _deadline(seconds):
    def alarm(signum, frame):
        raise _Hang

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


class Cases:
    """The counted cases of one suite (a row of the closing table)."""

    def __init__(self, suite):
        self.suite, self.counts = suite, Counter()

    def run(self, call, *, ok=None, clean=CLEAN):
        """Run one case and count it; return ``("accepted", value)`` or ``("refused", exc)``.

        ``ok(value)`` checks an accepted output (finite, in the box...). A refusal must be
        one of ``clean`` with a one-line message; any other exception, a hang or a failed
        ``ok`` is counted and fails the test.
        """
        self.counts["tried"] += 1
        try:
            with _deadline(HANG_SECONDS):
                value = call()
        except _Hang:
            self.counts["hangs"] += 1
            raise AssertionError("hang") from None
        except clean as exc:
            message = str(exc)
            if "\n" in message or not message:
                self.counts["tracebacks"] += 1
                raise AssertionError(f"refusal not one line: {message!r}") from exc
            self.counts["refused"] += 1
            return "refused", exc
        except Exception:
            self.counts["tracebacks"] += 1
            raise
        if ok is not None and not ok(value):
            self.counts["bad outputs"] += 1
            raise AssertionError(f"bad output {value!r}")
        self.counts["accepted"] += 1
        return "accepted", value

    def refused(self, call, err, match):
        """Assert a refusal of exactly the kind ``err``, in one line matching ``match``
        (counted; another exception type counts as a traceback)."""
        with pytest.raises(err, match=match):
            kind, exc = self.run(call, clean=(err,))
            if kind == "refused":
                raise exc

    def fixture(self):
        """A module-scoped autouse fixture that adds the counts to the table at the end."""

        @pytest.fixture(scope="module", autouse=True)
        def _report_cases():
            yield
            tally.add(self.suite, accepted=self.counts["accepted"],
                      refused=self.counts["refused"], traceback=self.counts["tracebacks"],
                      hang=self.counts["hangs"], non_finite=self.counts["bad outputs"])

        return _report_cases
