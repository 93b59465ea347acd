"""The CWRU Bearing Data Center's record catalogue: what each record number holds.

CWRU's own downloads are named by record number only (``105.mat``, ``3001.mat``); the
archive's mirrors rename them ``<rate>_<end>_End_<fault><size>[@pos]_<load>_<record>.mat``
(``12k_Drive_End_IR007_0_105.mat``). With this table a record named either way is read
on the right channel, at the right sample rate, and labelled for a benchmark.

Source: the Bearing Data Center's four data pages (normal baseline, 12 kHz drive end,
48 kHz drive end, 12 kHz fan end), as the public mirrors reproduce them; cross-checked in
the tests against the names of every record in ``../shared/data/cwru``. Some records'
variables carry another number than the file (``3001.mat`` holds ``X056_DE_time``;
``174.mat`` ``X173_DE_time``): `CWRU_ALIASES` maps those variable numbers back.

The 0.028 in faults (records 3001-3008) were seeded in NTN bearings "equivalent" to the
SKF 6205, of unstated geometry (the data pages say so): their defect frequencies are not
known, and `CWRURecord.bearing` is None for them.
"""

from __future__ import annotations

import dataclasses
import re

from .._errors import ParameterError

#: nominal shaft speed [rpm] by motor load [hp] (the data pages' tables)
CWRU_LOAD_RPM = {0: 1797.0, 1: 1772.0, 2: 1750.0, 3: 1730.0}

# (rate [kHz], end, fault, size [mils], o'clock or None) -> record numbers at 0, 1, 2, 3 hp
# (None where the set has no record at that load)
_SETS = {
    (48, "DE", "none", 0, None): (97, 98, 99, 100),
    # 12 kHz drive end
    (12, "DE", "inner", 7, None): (105, 106, 107, 108),
    (12, "DE", "ball", 7, None): (118, 119, 120, 121),
    (12, "DE", "outer", 7, 6): (130, 131, 132, 133),
    (12, "DE", "outer", 7, 3): (144, 145, 146, 147),
    (12, "DE", "outer", 7, 12): (156, 158, 159, 160),
    (12, "DE", "inner", 14, None): (169, 170, 171, 172),
    (12, "DE", "ball", 14, None): (185, 186, 187, 188),
    (12, "DE", "outer", 14, 6): (197, 198, 199, 200),
    (12, "DE", "inner", 21, None): (209, 210, 211, 212),
    (12, "DE", "ball", 21, None): (222, 223, 224, 225),
    (12, "DE", "outer", 21, 6): (234, 235, 236, 237),
    (12, "DE", "outer", 21, 3): (246, 247, 248, 249),
    (12, "DE", "outer", 21, 12): (258, 259, 260, 261),
    (12, "DE", "inner", 28, None): (3001, 3002, 3003, 3004),
    (12, "DE", "ball", 28, None): (3005, 3006, 3007, 3008),
    # 48 kHz drive end
    (48, "DE", "inner", 7, None): (109, 110, 111, 112),
    (48, "DE", "ball", 7, None): (122, 123, 124, 125),
    (48, "DE", "outer", 7, 6): (135, 136, 137, 138),
    (48, "DE", "outer", 7, 3): (148, 149, 150, 151),
    (48, "DE", "outer", 7, 12): (161, 162, 163, 164),
    (48, "DE", "inner", 14, None): (174, 175, 176, 177),
    (48, "DE", "ball", 14, None): (189, 190, 191, 192),
    (48, "DE", "outer", 14, 6): (201, 202, 203, 204),
    (48, "DE", "inner", 21, None): (213, 214, 215, 217),
    (48, "DE", "ball", 21, None): (226, 227, 228, 229),
    (48, "DE", "outer", 21, 6): (238, 239, 240, 241),
    (48, "DE", "outer", 21, 3): (250, 251, 252, 253),
    (48, "DE", "outer", 21, 12): (262, 263, 264, 265),
    # 12 kHz fan end (the fault in the fan-end SKF 6203)
    (12, "FE", "inner", 21, None): (270, 271, 272, 273),
    (12, "FE", "inner", 14, None): (274, 275, 276, 277),
    (12, "FE", "inner", 7, None): (278, 279, 280, 281),
    (12, "FE", "ball", 7, None): (282, 283, 284, 285),
    (12, "FE", "ball", 14, None): (286, 287, 288, 289),
    (12, "FE", "ball", 21, None): (290, 291, 292, 293),
    (12, "FE", "outer", 7, 6): (294, 295, 296, 297),
    (12, "FE", "outer", 7, 3): (298, 299, 300, 301),
    (12, "FE", "outer", 7, 12): (302, 305, 306, 307),
    (12, "FE", "outer", 14, 3): (310, 309, 311, 312),
    (12, "FE", "outer", 14, 6): (313, None, None, None),
    (12, "FE", "outer", 21, 6): (315, None, None, None),
    (12, "FE", "outer", 21, 3): (None, 316, 317, 318),
}

#: variable numbers that differ from their file's record number -> the record number
CWRU_ALIASES = {
    **{56 + k: 3001 + k for k in range(4)},  # IR 0.028 in: 3001-3004 hold X056-X059
    **{48 + k: 3005 + k for k in range(4)},  # ball 0.028 in: 3005-3008 hold X048-X051
    173: 174,  # 48 kHz IR 0.014 in at 0 hp
}

_BEARING = {"DE": "skf6205", "FE": "skf6203"}


@dataclasses.dataclass(frozen=True)
class CWRURecord:
    """One CWRU record, as the Bearing Data Center's tables describe it.

    Attributes:
        record: the record number (the file name of CWRU's own download).
        fs: sample rate [Hz] (12 kHz, or 48 kHz for the 48 kHz drive-end set and the
            normal baseline).
        end: ``"DE"`` or ``"FE"``: the faulted bearing's end, and its accelerometer
            channel (``"DE"`` for the normal baseline).
        fault: ``"none"``, ``"inner"``, ``"outer"`` or ``"ball"``.
        size_in: fault diameter [in] (0 for the normal baseline).
        position: an outer-race fault's o'clock position (3, 6, 12), else None.
        load_hp: motor load [hp], 0-3.
        bearing: the faulted bearing's catalogue name (``skf6205`` drive end,
            ``skf6203`` fan end), or None for the 0.028 in faults' NTN bearings, whose
            geometry CWRU does not give.
    """

    record: int
    fs: float
    end: str
    fault: str
    size_in: float
    position: int | None
    load_hp: int
    bearing: str | None

    @property
    def nominal_rpm(self) -> float:
        """The data pages' nominal speed at this load [rpm]."""
        return CWRU_LOAD_RPM[self.load_hp]

    @property
    def label(self) -> str:
        """A short label, e.g. ``"DE outer@6 0.007 in 0 hp"``, ``"normal baseline 0 hp"``."""
        if self.fault == "none":
            return f"normal baseline {self.load_hp} hp"
        pos = f"@{self.position}" if self.position else ""
        size = f" {self.size_in:.3f} in" if self.size_in else ""
        return f"{self.end} {self.fault}{pos}{size} {self.load_hp} hp"


def _build() -> dict[int, CWRURecord]:
    out = {}
    for (rate, end, fault, mils, pos), numbers in _SETS.items():
        for load, number in enumerate(numbers):
            if number is None:
                continue
            assert number not in out, number
            bearing = None if mils >= 28 else _BEARING[end]
            out[number] = CWRURecord(number, rate * 1000.0, end, fault, mils / 1000.0, pos,
                                     load, bearing)  # fmt: skip
    return out


#: every record of the Bearing Data Center's tables, by record number
CWRU_RECORDS: dict[int, CWRURecord] = _build()

_MIRROR = re.compile(
    r"(?:(?P<rate>12|48)k_(?P<end>Drive|Fan)_End_(?P<kind>IR|OR|B)(?P<size>[0-9]{3})"
    r"(?:@(?P<pos>[0-9]{1,2}))?|(?P<normal>normal))_(?P<load>[0-3])_(?P<record>[0-9]{1,6})"
    r"\.mat$",
    re.IGNORECASE | re.ASCII,
)
_KINDS = {"ir": "inner", "or": "outer", "b": "ball"}


def _base(name) -> str:
    return str(name).replace("\\", "/").rsplit("/", 1)[-1]


def cwru_record_from_name(name) -> CWRURecord | None:
    """The record an archive name describes, read from the name alone (no table):
    ``12k_Drive_End_OR007@6_0_130.mat``, ``12k_Fan_End_B007_0_282.mat``,
    ``normal_0_97.mat`` (the normal baseline: 48 kHz, drive end). None for a name of
    another form. A path's folder is ignored; case is not significant."""
    m = _MIRROR.search(_base(name))
    if not m:
        return None
    if m["normal"]:
        return CWRURecord(int(m["record"]), 48000.0, "DE", "none", 0.0, None,
                          int(m["load"]), _BEARING["DE"])  # fmt: skip
    end = "DE" if m["end"].lower() == "drive" else "FE"
    mils = int(m["size"])
    return CWRURecord(
        record=int(m["record"]),
        fs=float(m["rate"]) * 1000.0,
        end=end,
        fault=_KINDS[m["kind"].lower()],
        size_in=mils / 1000.0,
        position=int(m["pos"]) if m["pos"] else None,
        load_hp=int(m["load"]),
        bearing=None if mils >= 28 else _BEARING[end],
    )


def cwru_record(name) -> CWRURecord | None:
    """The CWRU record a file name (or number, or variable name) refers to, or None.

    Accepts CWRU's own download names (``105.mat``, ``3001.mat``), the mirrors' names
    (``12k_Drive_End_IR007_0_105.mat``, ``normal_0_97.mat``), a bare number (``105``)
    and a variable name (``X056_DE_time``, which `CWRU_ALIASES` maps to record 3001). A
    mirror name whose label contradicts the table for its number raises
    `ParameterError`, since one of the two is wrong. A path's folder is ignored.
    """
    if isinstance(name, bool):
        return None
    if isinstance(name, int):
        return CWRU_RECORDS.get(name)
    text = _base(name)
    var = re.fullmatch(r"X([0-9]{1,6})(?:_[A-Za-z]+_time|RPM)?", text, re.ASCII)
    if var:
        n = int(var.group(1))
        return CWRU_RECORDS.get(n) or CWRU_RECORDS.get(CWRU_ALIASES.get(n, -1))
    plain = re.fullmatch(r"([0-9]{1,6})(?:\.mat)?", text, re.ASCII | re.IGNORECASE)
    if plain:
        return CWRU_RECORDS.get(int(plain.group(1)))
    named = cwru_record_from_name(text)
    if named is None:
        return None
    rec = CWRU_RECORDS.get(named.record)
    if rec is None:
        return None
    if named != rec:
        raise ParameterError(
            f"{text}: its name says {named.label} ({named.fs / 1e3:g} kHz), but CWRU record "
            f"{rec.record} is {rec.label} ({rec.fs / 1e3:g} kHz)"
        )
    return rec


def cwru_label(name) -> CWRURecord | None:
    """The label a CWRU file's name gives it, as a benchmark labels its records: an
    archive name read as it stands (`cwru_record_from_name`; the name is the label even
    where the table differs), else the catalogue's entry for a download name, a number or
    a variable name (`cwru_record`); None for a name of neither kind."""
    info = cwru_record_from_name(name)
    return info if info is not None else cwru_record(name)  # no archive form: no conflict
