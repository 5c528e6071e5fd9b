"""Name registries for configs and the CLI: ``"poly:degree=3"`` -> ``Polynomial(degree=3)``.

A spec is ``name`` or ``name:key=value,key=value``. Values are parsed as Python literals when
they look like one (``3``, ``0.5``, ``true``, ``(1, 2)``) and kept as strings otherwise.
"""

import ast
import difflib

from .errors import ArgumentError, UnknownNameError


def parse_spec(spec):
    """Split ``"name:key=value,..."`` into ``(name, kwargs)``.

    >>> parse_spec("magnitude:delta=0.3")
    ('magnitude', {'delta': 0.3})
    """
    if not isinstance(spec, str) or not spec.strip():
        raise ArgumentError(f"spec must be a non-empty string, got {spec!r}")
    name, _, rest = spec.strip().partition(":")
    kwargs = {}
    for item in filter(None, (s.strip() for s in _split_top_level(rest))):
        key, eq, raw = item.partition("=")
        if not eq or not key.strip():
            raise ArgumentError(f"bad option {item!r} in spec {spec!r}: expected key=value")
        kwargs[key.strip()] = _literal(raw.strip())
    return name.strip().lower(), kwargs


def _split_top_level(text):
    """Split on commas that are not inside brackets, so ``center=(1,2)`` stays whole."""
    depth, start, out = 0, 0, []
    for i, ch in enumerate(text):
        if ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append(text[start:i])
            start = i + 1
    out.append(text[start:])
    return out


def _literal(raw):
    low = raw.lower()
    if low in ("true", "false"):
        return low == "true"
    if low in ("none", "null"):
        return None
    try:
        return ast.literal_eval(raw)
    except (ValueError, SyntaxError):
        return raw


class Registry:
    """A mapping from names to factories, with spec-string construction.

    Parameters
    ----------
    kind : str
        What the registry holds ("basis", "gate"), used in error messages.
    """

    def __init__(self, kind):
        self.kind = kind
        self._factories = {}

    def register(self, name, factory=None):
        """Register ``factory`` under ``name``; usable as a decorator."""

        def add(f):
            self._factories[name] = f
            return f

        return add if factory is None else add(factory)

    def names(self):
        """The registered names, sorted."""
        return sorted(self._factories)

    def items(self):
        """``(name, factory)`` pairs, sorted by name."""
        return sorted(self._factories.items())

    def get(self, spec, **overrides):
        """Build an object from a spec string; keyword ``overrides`` win over the spec's."""
        name, kwargs = parse_spec(spec)
        if name not in self._factories:
            close = difflib.get_close_matches(name, self._factories, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise UnknownNameError(
                f"unknown {self.kind} {name!r}{hint}; known: {', '.join(self.names())}"
            )
        kwargs.update(overrides)
        try:
            return self._factories[name](**kwargs)
        except TypeError as exc:
            raise ArgumentError(f"bad options for {self.kind} {name!r}: {exc}") from exc
