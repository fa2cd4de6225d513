"""Look-up tables: attainable sets and value functions, built offline, read online.

Build specs live in the top-level ``tables/`` folder (data, not a package:
``import tables`` is PyTables; an install ships them, :mod:`bridge.shipped`).
Built tables go where :func:`default_table_dir` says: beside the spec in a
checkout, ``$RASAUV_TABLES`` or the user's data folder for an install.  Offline: :func:`build_tables`.
Online: :class:`LookupTables` (candidates from a state, value functions) and
:func:`travel_time_field` for an obstacle once it is characterised.
"""

from autonomy.lookup.build import build_tables
from autonomy.lookup.frames import leg_frame, loiter_frame
from autonomy.lookup.interpolate import GridAxis, RegularGrid, kuhn_interpolate, kuhn_weights
from autonomy.lookup.obstacle_field import travel_time_field
from autonomy.lookup.spec import DEFAULT_SPEC_FILE, TableSpec, load_spec
from autonomy.lookup.store import StaleTableError, TableError, default_table_dir, open_table_dir
from autonomy.lookup.tables import CandidateSet, LookupTables, ValueTable, ensure_tables

__all__ = [
    "DEFAULT_SPEC_FILE",
    "CandidateSet",
    "GridAxis",
    "LookupTables",
    "RegularGrid",
    "StaleTableError",
    "TableError",
    "TableSpec",
    "ValueTable",
    "build_tables",
    "default_table_dir",
    "ensure_tables",
    "kuhn_interpolate",
    "kuhn_weights",
    "leg_frame",
    "load_spec",
    "loiter_frame",
    "open_table_dir",
    "travel_time_field",
]
