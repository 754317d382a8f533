"""One error type for bad input, so every stage reports file, field and expectation alike."""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input: a config value, a cycle file, a Parquet table or a parameter.

    The message always names where (file), what (field) and what was expected, e.g.
    ``resources/cycles/whtc.csv: field 'speed_pct' row 17: expected a number, got 'x'``.
    """

    def __init__(self, source: str, field: str, expected: str, got: object = None):
        self.source = str(source)
        self.field = str(field)
        self.expected = str(expected)
        self.got = got
        msg = f"{self.source}: field '{self.field}': expected {self.expected}"
        if got is not None:
            msg += f", got {got!r}"
        super().__init__(msg)


def nested_section(cls, section, source: str, parent: str, name: str):
    """The frozen dataclass ``cls`` of a nested config section: ``section`` itself when it is a
    ``cls`` already, the defaults for None, else built from the mapping's keys (its fields).
    InputError naming ``parent``'s field ``name`` for a non-mapping, ``source``'s key for an
    unknown one (section_spec)."""
    if isinstance(section, cls):
        return section
    if section is not None and not isinstance(section, dict):
        raise InputError(parent, name, "a mapping", section)
    return section_spec(cls, section, source)


def section_spec(cls, section, source: str):
    """The frozen dataclass ``cls`` built from a config section's keys: InputError(source,
    key, ...) for an unknown key or a missing field without a default, and a value the
    dataclass rejects re-raised with ``source``."""
    from collections.abc import Mapping
    from dataclasses import MISSING, fields

    if section is not None and not isinstance(section, Mapping):
        raise InputError(source, cls.__name__, "a mapping (a config section)",
                         type(section).__name__)
    section = dict(section or {})
    names = [f.name for f in fields(cls)]
    for key in section:
        if key not in names:
            raise InputError(source, key, f"one of {names}", "an unknown key")
    for f in fields(cls):
        if f.name not in section and f.default is MISSING and f.default_factory is MISSING:
            raise InputError(source, f.name, "a value", "missing")
    try:
        return cls(**section)
    except InputError as exc:
        raise InputError(source, exc.field, exc.expected, exc.got) from None
