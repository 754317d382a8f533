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
