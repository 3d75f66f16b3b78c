"""The one error of the bag modules, and the words for damage.

Every failure of a reader on a bag (a truncated or corrupted file, a CRC mismatch, fewer
messages than the metadata counts) is raised as one :class:`BagError` naming the bag, never as
the reader's own exception. A damaged file makes the readers fail in many ways, most of them
Python's own words for what went wrong inside the reader (``ord() expected a character`` for a
record cut short, ``cannot fit 'int' into an index-sized integer`` for a length field that
flipped); :func:`describe_damage` says instead what it means for the file.
"""

from __future__ import annotations

import os
import struct

__all__ = ['BagError', 'damaged', 'describe_damage']


class BagError(Exception):
    """A bag cannot be written, read or recovered."""


_CUT_SHORT = 'a record is cut short (the file ends early)'
_BAD_LENGTH = 'a record length is out of range (corrupted bytes)'
_BAD_TEXT = 'a name or text field is not UTF-8 (corrupted bytes)'
_BAD_RECORD = 'a record does not parse (corrupted bytes)'


def describe_damage(err: BaseException) -> str:
    """What ``err``, raised by a reader on a damaged file, means: one short clause.

    The readers' own errors (a CRC mismatch, a bad magic, a decompression failure) keep their
    message; Python's errors from inside a reader are put in words:

    >>> describe_damage(TypeError('ord() expected a character, but string of length 0 found'))
    'a record is cut short (the file ends early)'
    >>> describe_damage(OverflowError("cannot fit 'int' into an index-sized integer"))
    'a record length is out of range (corrupted bytes)'
    >>> describe_damage(ValueError('CRC mismatch in chunk 3'))
    'CRC mismatch in chunk 3'
    """
    text = str(err)
    if (isinstance(err, (EOFError, struct.error)) or 'ord() expected' in text
            or type(err).__name__ == 'EndOfFile'):
        return _CUT_SHORT
    if isinstance(err, (OverflowError, MemoryError)) or 'index-sized' in text:
        return _BAD_LENGTH
    if isinstance(err, UnicodeDecodeError):
        return _BAD_TEXT
    if isinstance(err, (TypeError, IndexError, KeyError, AttributeError, AssertionError)):
        return _BAD_RECORD
    if isinstance(err, ValueError) and ('negative' in text or 'out of range' in text):
        return _BAD_LENGTH
    return text or _BAD_RECORD


def damaged(path: str | os.PathLike[str], err: BaseException) -> BagError:
    """The error for a bag that a reader failed on (any exception: damage shows as many)."""
    return BagError(f'{path} is damaged or not a bag ({describe_damage(err)}); '
                    f'"dpf_bag recover {path} -o OUT" keeps its intact part')
