"""Reading the published Handovers@RPL layout unchanged: a ``dataset_pairwise/`` tree, a zip, or one folder.

Layout (see tests/fixtures/handovers_rpl_sample/README.md)::

    dataset_pairwise/PairN/metadata.txt
    dataset_pairwise/PairN/SettingK/SetM/handovers_PN_SM.zip           participant 1 gives
    dataset_pairwise/PairN/SettingK/SetM/handovers_reverse_PN_SM.zip   participant 2 gives

``Pair13_part1`` and ``Pair13_part2`` are pair 13; zips may also be extracted into folders of the same name.
Weight classes beyond the published settings (the synthetic generator's 1.0-2.0 kg batons) sit in a
``MassX.Ykg`` folder in place of ``SettingK`` (``dataset_pairwise/PairN/Mass1.4kg/SetM/...``); their
setting is 0 (none of the published ones) and their mass is read from the folder name.
A *handover folder* is any folder (on disk or inside a zip) holding ``Wrench_interaction_saved.csv``; its
pair, setting and direction come from the names along its path. Grip force is −Fz of the giver's and taker's
handle sensors; the wrench is the interaction sensor's, already in the giver→taker sense.
"""

from __future__ import annotations

import dataclasses as dc
import fnmatch
import logging
import os
import re
import zipfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path, PurePosixPath

import numpy as np

from gripmpc.data.handover import DataError

log = logging.getLogger(__name__)

INTERACTION_FILE = "Wrench_interaction_saved.csv"
GIVER_FILE = "Wrench_giver_saved.csv"
TAKER_FILE = "Wrench_taker_saved.csv"
POSE_FILE = "baton_pose_saved.csv"
WRENCH_HEADER = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
POSE_HEADER = ("x", "y", "z", "q0", "q1", "q2", "q3")

SETTING_MASS_KG = {1: 0.8, 2: 1.8, 3: 0.8}
"""Baton mass [kg] of each Handovers@RPL setting (3: 0.8 kg with the giver's vision impaired)."""


def mass_folder(mass_kg: float) -> str:
    """Folder name of a weight class outside the published settings: ``Mass1.4kg``, ``Mass2.0kg``."""
    return f"Mass{mass_kg:.1f}kg" if round(mass_kg, 1) == mass_kg else f"Mass{mass_kg:g}kg"


_PAIR = re.compile(r"^pair[_ ]?(\d+)(?:_part\d+)?$", re.IGNORECASE)
_SETTING = re.compile(r"^setting[_ ]?(\d+)$", re.IGNORECASE)
_SET = re.compile(r"^set[_ ]?(\d+)$", re.IGNORECASE)
_MASS = re.compile(r"^mass[_ ]?(\d+(?:\.\d+)?)kg$", re.IGNORECASE)
_ZIPNAME = re.compile(r"^handovers_(reverse_)?p(\d+)_s(\d+)(?:_\w+)?$", re.IGNORECASE)


@dc.dataclass(frozen=True)
class HandoverSource:
    """Where one handover folder lies and what its path says about it.

    Attributes:
        source: printable location (``path/to/folder`` or ``file.zip:inner/folder``).
        pair: pair number (0 if the path does not say).
        setting: setting number (0 if unknown).
        reverse: True below a ``handovers_reverse_*`` zip or folder.
        mass_kg: object mass [kg]: the setting's (:data:`SETTING_MASS_KG`) or a ``MassX.Ykg`` folder's;
            0 if unknown.
        read: returns the text of a file of the folder by base name (KeyError if absent).
    """

    source: str
    pair: int
    setting: int
    reverse: bool
    read: Callable[[str], str]
    mass_kg: float = 0.0


def path_info(parts: Sequence[str]) -> tuple[int, int, bool]:
    """(pair, setting, reverse) read from path components (Handovers@RPL names); 0/False where unknown.

    The setting comes from a ``SettingK`` folder, else from the set number (``SetM`` or ``handovers_PN_SM``:
    sets 2k-1 and 2k belong to setting k).
    """
    pair = setting = set_number = 0
    reverse = False
    for part in parts:
        stem = part[:-4] if part.lower().endswith(".zip") else part
        if m := _PAIR.match(stem):
            pair = int(m.group(1))
        elif m := _SETTING.match(stem):
            setting = int(m.group(1))
        elif m := _SET.match(stem):
            set_number = int(m.group(1))
        elif m := _ZIPNAME.match(stem):
            reverse = bool(m.group(1))
            pair = pair or int(m.group(2))
            set_number = set_number or int(m.group(3))
        elif stem.lower().startswith("handovers_reverse"):
            reverse = True
    if not setting and set_number and path_mass(parts) == 0.0:
        setting = (set_number + 1) // 2
    return pair, setting, reverse


def path_mass(parts: Sequence[str], setting: int = 0) -> float:
    """Object mass [kg] a path says: a ``MassX.Ykg`` component, else the setting's mass, else 0 (unknown)."""
    for part in parts:
        if m := _MASS.match(part):
            return float(m.group(1))
    return SETTING_MASS_KG.get(setting, 0.0)


def _matches(path: str, exclude: Sequence[str]) -> bool:
    """True if a glob pattern matches the whole (posix) path or one of its components."""
    if not exclude:
        return False
    parts = PurePosixPath(path).parts
    return any(fnmatch.fnmatch(path, pat) or any(fnmatch.fnmatch(p, pat) for p in parts) for pat in exclude)


def _folder_reader(folder: Path) -> Callable[[str], str]:
    def read(name: str) -> str:
        f = folder / name
        if not f.is_file():
            raise KeyError(name)
        try:
            return f.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise DataError(f"{f}: cannot read: {e}") from e

    return read


def zip_sources(
    path: Path, exclude: Sequence[str] = (), outer: Sequence[str] = ()
) -> Iterator[HandoverSource]:
    """Handover folders inside one zip, read through one open handle while the caller iterates.

    Args:
        path: the zip file.
        exclude: glob patterns matched against ``zip/inner/folder`` paths and their components.
        outer: path components above the zip (to read pair/setting from the tree).

    Raises:
        DataError: if the file is not a readable zip (raised before the first handover is yielded).
    """
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError) as e:
        raise DataError(f"{path}: not a readable zip file ({e})") from e
    return _zip_members(zf, path, exclude, outer)


def _zip_members(
    zf: zipfile.ZipFile, path: Path, exclude: Sequence[str], outer: Sequence[str]
) -> Iterator[HandoverSource]:
    with zf:
        names = [n for n in zf.namelist() if not n.startswith("__MACOSX/") and not n.endswith("/")]
        folders: dict[str, dict[str, str]] = {}
        for n in names:
            p = PurePosixPath(n)
            folders.setdefault(str(p.parent), {})[p.name] = n
        for folder in sorted(folders):
            members = folders[folder]
            if INTERACTION_FILE not in members:
                continue
            inner = [] if folder == "." else list(PurePosixPath(folder).parts)
            where = f"{path}:{folder}" if inner else str(path)
            if _matches(str(path) + "/" + folder, exclude):
                continue
            parts = [*outer, path.name, *inner]
            pair, setting, reverse = path_info(parts)
            mass = path_mass(parts, setting)

            def read(name: str, members=members) -> str:
                if name not in members:
                    raise KeyError(name)
                try:
                    return zf.read(members[name]).decode("utf-8")
                except (zipfile.BadZipFile, OSError, UnicodeDecodeError, ValueError) as e:  # e.g. CRC error
                    raise DataError(f"{path}:{members[name]}: cannot read: {e}") from e

            yield HandoverSource(where, pair, setting, reverse, read, mass)


def iter_sources(
    root: Path, exclude: Sequence[str] = (), on_bad_zip: Callable[[Path, DataError], None] | None = None
) -> Iterator[HandoverSource]:
    """Every handover folder under ``root`` (a tree, a zip or one handover folder), in sorted path order.

    An extracted folder beside a zip of the same stem is read once (the folder). A zip that cannot be opened
    is passed to ``on_bad_zip`` (or raised when that is None).

    Raises:
        DataError: a bad zip when ``on_bad_zip`` is None.
    """
    root = Path(root)
    if root.is_file():
        yield from zip_sources(root, exclude, root.resolve().parent.parts)
        return
    for dirpath, dirnames, filenames in os.walk(root):
        here = Path(dirpath)
        dirnames[:] = sorted(d for d in dirnames if not _matches(str(here / d), exclude))
        if INTERACTION_FILE in filenames:
            pair, setting, reverse = path_info(here.resolve().parts)
            mass = path_mass(here.resolve().parts, setting)
            dirnames[:] = []
            yield HandoverSource(str(here), pair, setting, reverse, _folder_reader(here), mass)
            continue
        for f in sorted(filenames):
            if not f.lower().endswith(".zip") or _matches(str(here / f), exclude):
                continue
            if f[:-4] in dirnames:  # already extracted beside it
                continue
            try:
                yield from zip_sources(here / f, exclude, here.resolve().parts)
            except DataError as e:
                if on_bad_zip is None:
                    raise
                on_bad_zip(here / f, e)


def read_wrench_file(src: HandoverSource, name: str) -> np.ndarray:
    """(T, 6) ``Fx..Tz`` table of one of a handover folder's wrench files.

    Raises:
        DataError: file missing, empty, a missing column, a non-numeric or non-finite cell (naming file,
            line and column).
    """
    from gripmpc.data.tables import read_table

    try:
        text = src.read(name)
    except KeyError:
        raise DataError(f"{src.source}: missing file {name}") from None
    return read_table(f"{src.source}/{name}", text, WRENCH_HEADER)


def read_signals(src: HandoverSource) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(wrench (T, 6) [N, N·m], grip_giver (T,) [N], grip_taker (T,) [N]) of one handover folder.

    Grip = −Fz of each handle sensor. Files of different lengths are cut to the shortest.

    Raises:
        DataError: as :func:`read_wrench_file`.
    """
    wrench = read_wrench_file(src, INTERACTION_FILE)
    giver = read_wrench_file(src, GIVER_FILE)
    taker = read_wrench_file(src, TAKER_FILE)
    n = min(len(wrench), len(giver), len(taker))
    if not len(wrench) == len(giver) == len(taker):
        log.warning(
            "%s: files differ in length (interaction %d, giver %d, taker %d rows); using the first %d",
            src.source,
            len(wrench),
            len(giver),
            len(taker),
            n,
        )
    return wrench[:n], -giver[:n, 2], -taker[:n, 2]
