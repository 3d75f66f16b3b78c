"""The one error of the bag modules.

Every failure of a reader on a bag (a truncated or corrupted file, a CRC mismatch, fewer
messages than the metadata counts) is raised as one :class:`BagError` naming the bag
(:func:`damaged`), never as the reader's own exception.
"""

from __future__ import annotations

import os

__all__ = ['BagError', 'damaged']


class BagError(Exception):
    """A bag cannot be written, read or recovered."""


def damaged(path: str | os.PathLike[str], err: BaseException) -> BagError:
    """The error for a bag that a reader failed on (any exception: damage shows as many)."""
    detail = str(err) or type(err).__name__
    return BagError(f'{path} is damaged or not a bag ({detail}); '
                    f'"dpf_bag recover {path} -o OUT" keeps its intact part')
