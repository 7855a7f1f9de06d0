"""The errors of the bag package, in one module (as ``rosbags.rosbag2.errors``).

Each subclasses what it is, so callers that only know the standard library or
:mod:`nao_gpdm.exceptions` still catch it: bad bag contents are a
:class:`~nao_gpdm.exceptions.DataError` (a ``ValueError``), a bag that cannot be
created or written is an ``OSError``. The modules that raise them re-export them
(``from nao_gpdm.bag.reader import BagReadError`` keeps working).
"""

from __future__ import annotations

from nao_gpdm.exceptions import DataError

__all__ = [
    "BagExistsError",
    "BagReadError",
    "BagWriteError",
    "IncompleteBagError",
    "MessageTypeError",
    "MetadataError",
    "QosError",
]


class BagReadError(DataError):
    """A bag that cannot be read: not a bag, corrupt, or unreadable."""


class IncompleteBagError(BagReadError):
    """An MCAP file without summary/footer, as a killed recorder leaves it.

    ``nao-gpdm bag recover`` completes such a bag with every complete chunk.
    """


class MetadataError(DataError):
    """A ``metadata.yaml`` that is missing, unparsable or lacks a required key."""


class QosError(DataError):
    """A QoS profile that cannot be understood; the message names the field."""


class MessageTypeError(DataError):
    """A message type name that is malformed or that no definition source knows."""


class BagExistsError(FileExistsError):
    """The bag directory exists already; bags are never overwritten."""


class BagWriteError(OSError):
    """The bag cannot be created or written (permissions, disk full, closed writer)."""
