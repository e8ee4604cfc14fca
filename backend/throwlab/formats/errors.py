"""The one error type of the readers: bad input, named by file, line and column or field.

Readers raise :class:`InputError` for anything wrong with the *data a user supplied* (a file, a bundle, a
``session.json``); programming errors stay ordinary exceptions. The message is meant for a coach: it says
where the problem is, what is wrong and, where useful, what was expected.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input, located as precisely as the reader could.

    Attributes:
        file: the file name as the user knows it (``"upper_arm.csv"``, ``"session.json"``, or the bundle path
            for problems of the bundle as a whole).
        line: 1-based line number in ``file`` (the header is line 1), or None.
        field: the column name (CSV, e.g. ``"Gyroscope Y (deg/s)"``) or JSON path (e.g.
            ``"athlete.upper_arm.mass_kg"``) concerned, or None.
        reason: what is wrong, in plain words (and what was expected).

    ``str(err)`` joins the parts that are not None, e.g.
    ``upper_arm.csv, line 12, column "Gyroscope Y (deg/s)": not a number: 'abc'``. The field is called
    "column" for ``.csv`` files and "field" otherwise. Instances pickle (worker processes send them back).
    """

    def __init__(self, file: str, reason: str, line: int | None = None, field: str | None = None) -> None:
        self.file = file
        self.reason = reason
        self.line = line
        self.field = field
        super().__init__(self._message())

    def _message(self) -> str:
        where = [self.file]
        if self.line is not None:
            where.append(f"line {self.line}")
        if self.field is not None:
            kind = "column" if self.file.lower().endswith(".csv") else "field"
            where.append(f'{kind} "{self.field}"')
        return f"{', '.join(where)}: {self.reason}"

    def __str__(self) -> str:
        return self._message()

    def __reduce__(self):
        return (type(self), (self.file, self.reason, self.line, self.field))
