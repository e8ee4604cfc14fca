"""Readers and writers: session bundles (x-io CSV + session.json, folder or zip).

Everything here turns user files into the core's input types (``throwlab.motion.recording``,
``throwlab.motion.anthropometry``) and raises :class:`InputError` naming file, line and column on bad input.
"""

from throwlab.formats.bundle import (
    FOREARM_FILE,
    SESSION_FILE,
    UPPER_ARM_FILE,
    SessionBundle,
    athlete_from_json,
    athlete_to_json,
    load_bundle,
    parse_session_json,
    write_bundle,
)
from throwlab.formats.errors import InputError
from throwlab.formats.xio_csv import (
    XIO_COLUMNS,
    XIO_COLUMNS_NO_MAG,
    format_xio_csv,
    read_xio_csv,
    write_xio_csv,
)

__all__ = [
    "FOREARM_FILE",
    "SESSION_FILE",
    "UPPER_ARM_FILE",
    "XIO_COLUMNS",
    "XIO_COLUMNS_NO_MAG",
    "InputError",
    "SessionBundle",
    "athlete_from_json",
    "athlete_to_json",
    "format_xio_csv",
    "load_bundle",
    "parse_session_json",
    "read_xio_csv",
    "write_bundle",
    "write_xio_csv",
]
