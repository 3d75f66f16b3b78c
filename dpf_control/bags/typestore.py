"""Message definitions and type hashes for bags: the ROS 2 Jazzy typestore of ``rosbags``.

Every channel a bag writes carries its full ``ros2msg`` definition and its RIHS01 type hash;
both come from the Jazzy typestore unless the channel brings its own (a recovered bag keeps
the definitions its files stored).
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from dpf_control.bags.errors import BagError

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ['jazzy_typestore', 'rosbags_version', 'schema_hash']


@functools.cache
def jazzy_typestore() -> Typestore:
    """The rosbags typestore with the message definitions of ROS 2 Jazzy."""
    return get_typestore(Stores.ROS2_JAZZY)


def schema_hash(name: str, encoding: str, data: str) -> str:
    """The RIHS01 hash of message type ``name`` defined by ``data`` (``ros2msg`` text), or of
    the Jazzy definition for another encoding.

    Raises:
        BagError: Neither is available.
        Exception: ``data`` does not parse (rosbags' own error).
    """
    if encoding == 'ros2msg':
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(data, name))
        return store.hash_rihs01(name)
    typestore = jazzy_typestore()
    if name in typestore.fielddefs:
        return typestore.hash_rihs01(name)
    raise BagError(f'cannot hash schema {name!r} with encoding {encoding!r}')


@functools.cache
def rosbags_version() -> str:
    """The installed rosbags version (named in each MCAP header's library string)."""
    from importlib.metadata import version

    return version('rosbags')
