"""The hardening suites' case counts, one table at the end of a pytest run.

Each suite adds its counts with :func:`add` (a suite name and outcome counts); the conftest
prints the table after pytest's summary, one row per suite:

- ``refused``: a bad input refused cleanly (the project's error, one line, naming it);
- ``accepted``: a valid input (or a damaged file that still reads back intact) accepted,
  with an output that passed the suite's checks (finite, in the box, shapes);
- ``fallback``: a documented fallback with its status (the MPC's, the shared step's);
- the failure columns (traceback, hang, garbage, non-finite, lost): the suites count them
  where they can tell; any of them also fails its test, so a green run has zeros there.
"""

from collections import Counter, defaultdict

OK = ("refused", "accepted", "fallback")
FAILURES = ("traceback", "hang", "garbage", "non-finite", "lost")
TALLY = defaultdict(Counter)


def add(suite, **counts):
    """Add outcome counts (keywords among :data:`OK` and :data:`FAILURES`, with ``_`` for
    ``-``) to ``suite``'s row."""
    for key, n in counts.items():
        key = key.replace("_", "-")
        if key not in OK + FAILURES:
            raise KeyError(f"unknown outcome {key!r}")
        TALLY[suite][key] += int(n)


def table():
    """The tally as text lines (empty when no suite counted anything)."""
    if not TALLY:
        return []
    head = ("suite", "tried", *OK, *FAILURES)
    rows = []
    for suite, c in sorted(TALLY.items()):
        rows.append((suite, sum(c.values()), *(c[k] for k in OK + FAILURES)))
    total = ("total", *(sum(r[i] for r in rows) for i in range(1, len(head))))
    rows.append(total)
    width = max(len(r[0]) for r in rows)
    lines = [f"{head[0]:{width}s} " + " ".join(f"{h:>10s}" for h in head[1:])]
    lines += [f"{r[0]:{width}s} " + " ".join(f"{v:>10d}" for v in r[1:]) for r in rows]
    return lines


def dump():
    """The counts as plain dicts (what an xdist worker hands to the controller)."""
    return {suite: dict(c) for suite, c in TALLY.items()}


def merge(counts):
    """Add the counts of :func:`dump` from another process."""
    for suite, c in counts.items():
        add(suite, **{k.replace("-", "_"): n for k, n in c.items()})
