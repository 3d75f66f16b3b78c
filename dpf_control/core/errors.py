"""Errors of the path geometry core (``geometry``, ``paths``, ``pathspec``)."""

from __future__ import annotations


class PathError(ValueError):
    """A path or path segment that cannot be built: bad numbers, gaps, degenerate segments."""


class PathSpecError(PathError):
    """A path description (spec text, YAML, path file) that cannot be parsed.

    ``statement`` is the 1-based position of the offending statement (or YAML list item) when
    there is one, ``token`` the offending word when there is one.
    """

    def __init__(self, message: str, *, statement: int | None = None,
                 token: str | None = None) -> None:
        super().__init__(message)
        self.statement = statement
        self.token = token
