"""Read and write LCM event log files (the format of ``lcm-logger`` / ``lcm-logplayer``).

pydrake 1.51's Python bindings have no ``DrakeLcmLog`` and the ``lcm`` Python package is not installed, so
the (small, stable) file format is written here. Each event, all integers big-endian::

    uint32 sync word 0xEDA1DA01 | int64 event number | int64 timestamp [us] | int32 channel length |
    int32 data length | channel (ASCII, no terminator) | data (the encoded message)

The controller logs every message at the time it used it (the tick's time on its clock), so feeding the
events back tick by tick reproduces its commands (:func:`gripmpc.hardware.replay_log`).
"""

import dataclasses as dc
import struct
from collections.abc import Iterator
from pathlib import Path

SYNC = 0xEDA1DA01
_HEADER = struct.Struct(">IqqII")


@dc.dataclass(frozen=True)
class LogEvent:
    """One event: its number, timestamp [us], channel and encoded message bytes."""

    number: int
    utime: int
    channel: str
    data: bytes


class LcmLogWriter:
    """Append events to an LCM log file (``with LcmLogWriter(path) as log: log.write(t_us, ch, data)``)."""

    def __init__(self, path: str | Path):
        self._file = open(path, "wb")  # noqa: SIM115 (closed by close() / the context manager)
        self._count = 0

    def write(self, utime: int, channel: str, data: bytes) -> None:
        name = channel.encode("ascii")
        self._file.write(_HEADER.pack(SYNC, self._count, int(utime), len(name), len(data)) + name + data)
        self._count += 1

    def close(self) -> None:
        self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def read_log(path: str | Path) -> Iterator[LogEvent]:
    """The events of an LCM log file, in file order.

    Raises:
        ValueError: naming the file and byte offset of a bad sync word or a truncated event.
    """
    blob = Path(path).read_bytes()
    offset = 0
    while offset < len(blob):
        if offset + _HEADER.size > len(blob):
            raise ValueError(f"{path}: byte {offset}: truncated event header")
        sync, number, utime, n_channel, n_data = _HEADER.unpack_from(blob, offset)
        if sync != SYNC:
            raise ValueError(f"{path}: byte {offset}: bad sync word {sync:#010x} (not an LCM log)")
        start = offset + _HEADER.size
        end = start + n_channel + n_data
        if end > len(blob):
            raise ValueError(f"{path}: byte {offset}: truncated event {number}")
        channel = blob[start : start + n_channel].decode("ascii")
        yield LogEvent(number=number, utime=utime, channel=channel, data=blob[start + n_channel : end])
        offset = end
