"""One declaration per setting: its default, unit and allowed values.

A scenario's field is declared with `setting`::

    dt: float = setting(3.6e-6, "s", Positive())

`check_settings` validates every declared field of a scenario by its
`Allowed` (through `rtcontrol._validation`, whose messages name the setting,
its value and the allowed range), so a scenario's ``__post_init__`` keeps only
the constraints between settings. `describe` gives the rows of
``rtcontrol settings`` and of the docs' settings tables (name, default, unit,
allowed values); the meaning comes from the scenario's numpydoc docstring.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from dataclasses import dataclass
from typing import Callable

from ._validation import (
    check_choice,
    check_integer,
    check_nonnegative,
    check_open_interval,
    check_positive,
    check_unit_interval,
)

__all__ = ["Allowed", "Choice", "Custom", "Finite", "Integer", "NonNegative", "Open",
           "Positive", "Rate", "check_settings", "describe", "documented", "markdown_table",
           "setting"]

#: Largest magnitude of positions, offsets and coefficients: the kernels
#: square and multiply them (energies, window powers), 1e100 keeps such
#: products finite.
FINITE_LIMIT = 1e100


class Allowed(abc.ABC):
    """What a setting may hold: `check` raises (ValueError or TypeError, naming
    the setting, its value and the range) unless `value` is allowed; `text`
    says what is. ``optional`` allows None too."""

    optional: bool = False

    @abc.abstractmethod
    def check(self, name: str, value, owner) -> None:
        """Raise unless `value` is allowed for the setting `name` of `owner`."""

    @abc.abstractmethod
    def text(self) -> str:
        """What is allowed, as the docs and ``rtcontrol settings`` say it."""

    def validate(self, name: str, value, owner) -> None:
        if value is None and self.optional:
            return
        self.check(name, value, owner)

    def describe(self) -> str:
        return self.text() + (", or None" if self.optional else "")


def _g(v) -> str:
    return f"{v:g}"


@dataclass(frozen=True)
class Positive(Allowed):
    """Finite and > 0; with `high`, in ``(0, high]`` (``[low, high]`` with a
    `low`), in `unit` for the message."""

    high: float | None = None
    low: float = 0.0
    unit: str = ""
    optional: bool = False

    def check(self, name, value, owner):
        check_positive(name, value, self.high, self.unit, self.low)

    def text(self):
        if self.high is None:
            return "> 0"
        return f"{'(0' if self.low == 0 else '[' + _g(self.low)}, {_g(self.high)}]"


@dataclass(frozen=True)
class NonNegative(Allowed):
    """Finite and >= 0."""

    optional: bool = False

    def check(self, name, value, owner):
        check_nonnegative(name, value)

    def text(self):
        return ">= 0"


@dataclass(frozen=True)
class Open(Allowed):
    """In the open interval ``(low, high)``."""

    low: float = 0.0
    high: float = 1.0
    optional: bool = False

    def check(self, name, value, owner):
        check_open_interval(name, value, self.low, self.high)

    def text(self):
        return f"({_g(self.low)}, {_g(self.high)})"


@dataclass(frozen=True)
class Rate(Allowed):
    """A probability per sample: in ``[0, 1)``."""

    optional: bool = False

    def check(self, name, value, owner):
        check_unit_interval(name, value)

    def text(self):
        return "[0, 1)"


@dataclass(frozen=True)
class Integer(Allowed):
    """An integer >= `low`, <= `high` if given (a number, or a function of the
    scenario, e.g. its number of samples, with `why` saying what it is);
    ``flag``: 0 or 1, a bool taken."""

    low: int = 1
    high: int | Callable | None = None
    why: str = ""
    flag: bool = False
    optional: bool = False

    def check(self, name, value, owner):
        high = self.high(owner) if callable(self.high) else self.high
        check_integer(name, value, self.low, high, self.why, flag=self.flag)

    def text(self):
        if self.flag:
            return "0 or 1"
        if self.high is None:
            return f"integer >= {self.low}"
        high = self.why.removeprefix("at most ") if callable(self.high) else self.high
        return f"integer in [{self.low}, {high}]"


@dataclass(frozen=True)
class Choice(Allowed):
    """One of `choices`."""

    choices: tuple = ()
    optional: bool = False

    def check(self, name, value, owner):
        check_choice(name, value, self.choices)

    def text(self):
        return "one of " + ", ".join(map(str, self.choices))


@dataclass(frozen=True)
class Finite(Allowed):
    """A finite real number within +-`FINITE_LIMIT`."""

    optional: bool = False

    def check(self, name, value, owner):
        try:
            v = float(value)
        except (TypeError, ValueError):
            v = math.nan
        if isinstance(value, bool) or not (math.isfinite(v) and abs(v) <= FINITE_LIMIT):
            raise ValueError(f"{name} must be finite, in [{-FINITE_LIMIT:g}, "
                             f"{FINITE_LIMIT:g}]; got {name}={value!r}")

    def text(self):
        return f"finite, in [{-FINITE_LIMIT:g}, {FINITE_LIMIT:g}]"


@dataclass(frozen=True)
class Custom(Allowed):
    """Checked by ``function(name, value)``; `what` says what is allowed."""

    function: Callable = None
    what: str = ""
    optional: bool = False

    def check(self, name, value, owner):
        self.function(name, value)

    def text(self):
        return self.what


def setting(default, unit: str = "", allowed: Allowed | None = None, doc: str = ""):
    """A scenario field: its `default`, `unit` (``''``: none), what it may
    hold (`allowed`; None: checked with the settings it depends on) and what
    it is (`doc`: its first sentence is the one-line meaning)."""
    return dataclasses.field(default=default, metadata={
        "unit": unit, "allowed": allowed, "doc": " ".join(doc.split())})


def _first_sentence(text: str) -> str:
    import re

    return re.split(r"(?<=[a-z0-9)'`])\. ", text, maxsplit=1)[0].rstrip(".")


def default_text(value) -> str:
    """A default as the user types it: floats to 6 significant digits."""
    if isinstance(value, float):
        return repr(value) if len(repr(value)) <= 8 else f"{value:.6g}"
    if isinstance(value, tuple):
        return "(" + ", ".join(default_text(v) for v in value) + ")"
    return repr(value)


def _fields(cls) -> list:
    """The fields of `cls`: its own first, then those of its bases (mixins) in
    method resolution order."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    names = [n for klass in cls.__mro__ for n in vars(klass).get("__annotations__", {})
             if n in fields]
    return [fields[n] for n in dict.fromkeys(names)]


def documented(cls):
    """Class decorator: append to the docstring of the dataclass `cls` the
    numpydoc Parameters section of its declared settings (`setting`): per
    field its type, what it is, its unit, allowed values and default."""
    import inspect
    import textwrap

    lines = ["Parameters", "----------"]
    for f in _fields(cls):
        kind = "(float, float)" if f.type == "tuple" else f.type
        allowed = f.metadata.get("allowed")
        facts = [f"unit: {f.metadata['unit']}"] if f.metadata.get("unit") else []
        if allowed is not None:
            facts.append(f"allowed: {allowed.describe()}")
        facts.append(f"default: ``{default_text(f.default)}``")
        text = f"{f.metadata.get('doc', '')} [{'; '.join(facts)}]"
        lines.append(f"{f.name} : {kind}")
        lines += textwrap.wrap(text, 76, initial_indent="    ", subsequent_indent="    ")
    cls.__doc__ = inspect.cleandoc(cls.__doc__ or "") + "\n\n" + "\n".join(lines) + "\n"
    return cls


def check_settings(obj, names=None) -> None:
    """Validate every declared field of `obj` (or those in `names`) by its
    `Allowed`, in declaration order."""
    for f in dataclasses.fields(obj):
        allowed = f.metadata.get("allowed")
        if allowed is not None and (names is None or f.name in names):
            allowed.validate(f.name, getattr(obj, f.name), obj)


def describe(cls) -> list:
    """(name, default, unit, allowed, meaning) of every field of the scenario
    class `cls`, from its declaration (`setting`; the meaning is the first
    sentence of its `doc`)."""
    rows = []
    for f in _fields(cls):
        allowed = f.metadata.get("allowed")
        default = (f.default if f.default is not dataclasses.MISSING
                   else f.default_factory() if f.default_factory is not dataclasses.MISSING
                   else "")
        rows.append((f.name, default, f.metadata.get("unit", ""),
                     allowed.describe() if allowed is not None else "",
                     _first_sentence(f.metadata.get("doc", ""))))
    return rows


def markdown_table(cls) -> str:
    """`describe` of `cls` as a Markdown table (the docs' settings pages)."""
    def cell(text) -> str:
        return str(text).replace("|", "\\|")

    lines = ["| setting | default | unit | allowed | meaning |", "|---|---|---|---|---|"]
    lines += [f"| `{n}` | `{default_text(d)}` | {cell(u)} | {cell(a)} | {cell(m)} |"
              for n, d, u, a, m in describe(cls)]
    return "\n".join(lines) + "\n"
