"""Handover data: the Handovers@RPL reader, the long-form CSV, crossing detection and a synthetic generator.

numpy only (no torch, no pydrake). Every source becomes :class:`Handover` records centred on the grip crossing
at :data:`RATE_HZ`::

    from gripmpc.data import SynthConfig, load_handovers, write_synthetic
    write_synthetic("out/synth", SynthConfig(per_set=2))
    report = load_handovers("out/synth", settings=(1, 2))
    print(report.format_summary())
"""

from gripmpc.data.crossing import (
    WINDOW_AFTER_S,
    WINDOW_BEFORE_S,
    SkipHandover,
    crossing_position,
    find_crossing,
    make_handover,
    taker_grasp_start,
)
from gripmpc.data.handover import (
    GRIP_THRESHOLD,
    RATE_HZ,
    TARE_WINDOW_S,
    WRENCH_NAMES,
    DataError,
    Handover,
    giver_hold_tare,
)
from gripmpc.data.loader import LoadReport, load_handovers
from gripmpc.data.longform import CSV_COLUMNS, read_csv, write_csv
from gripmpc.data.synthetic import SynthConfig, synthesize_handover, write_synthetic

__all__ = [
    "CSV_COLUMNS",
    "GRIP_THRESHOLD",
    "RATE_HZ",
    "TARE_WINDOW_S",
    "WINDOW_AFTER_S",
    "WINDOW_BEFORE_S",
    "WRENCH_NAMES",
    "DataError",
    "Handover",
    "LoadReport",
    "SkipHandover",
    "SynthConfig",
    "crossing_position",
    "find_crossing",
    "giver_hold_tare",
    "load_handovers",
    "make_handover",
    "read_csv",
    "synthesize_handover",
    "taker_grasp_start",
    "write_csv",
    "write_synthetic",
]
