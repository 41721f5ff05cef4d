"""Laser-tracker exports: readers and writers (see ``TRACKER.md``).

Read (:func:`read_tracker`):

* Spatial Analyzer ASCII point exports, with or without ``//`` header lines
  (``// AXES = CARTESIAN: X,  Y,  Z (mm)``, ``// Collection,  Group,  Point,  X,  Y,  Z``),
  any naming style (Collection/Group/Point, Group/Point, Point, none), comma(+spaces) or spaces;
* plain CSV/TXT: comma, semicolon, tab or space separated, ``.`` or ``,`` decimals, ``#`` or ``//``
  comments, a header row or none; columns found by name, by their content, or given with
  ``columns`` (``"name,x,y,z,t"`` in order, ``-`` to skip; or ``"x=3,y=4,z=5,t=Time"`` by 1-based
  index or header name);
* units ``mm``, ``cm``, ``m`` or ``in`` from ``(mm)``/``[m]``/``_mm`` in the header, else given,
  else from the size of the trial (``expected_extent_mm``), else from the numbers' magnitude;
* time stamps in a time column: seconds (epoch or relative), ``(ms)`` columns, ISO 8601, or a
  ``strptime`` format; without one, rows are ``1/rate_hz`` apart (every row, flagged or not, takes
  its slot, so a beam break keeps its length);
* a status column: ``ok``/``valid``/``0``/… is good; anything else (``no target locked``,
  ``target out of range``, ``trigger time violation``, a non-zero code) is a flag. Rows without
  coordinates (empty, ``nan``, ``---``) are lost-beam rows. Flagged and lost rows are kept in
  :class:`TrackerData` with their status and counted in ``dropped``; they are never interpolated.

Anything else raises :class:`~snakecli.errors.TrackerFormatError` naming the file, the line, what
is wrong and what is allowed.

Write: :func:`write_csv` (``t_s,x_mm,y_mm,z_mm,status,source_time``) and :func:`write_tum`
(``t x y z qx qy qz qw`` in metres, identity orientation, good points only), both atomically.
"""

from __future__ import annotations

import datetime as _dt
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from snakecli.errors import InputError, TrackerFormatError
from snakecli.io.files import atomic_write_text

UNIT_TO_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4}
_UNIT_WORDS = {"mm": "mm", "millimeter": "mm", "millimeters": "mm", "millimetre": "mm", "millimetres": "mm",
               "cm": "cm", "m": "m", "meter": "m", "meters": "m", "metre": "m", "metres": "m",
               "in": "in", "inch": "in", "inches": "in"}
_ALIASES = {
    "x": {"x", "posx", "positionx", "px", "xcoord", "xcoordinate", "xvalue", "xmeas", "measx", "xpos"},
    "y": {"y", "posy", "positiony", "py", "ycoord", "ycoordinate", "yvalue", "ymeas", "measy", "ypos"},
    "z": {"z", "posz", "positionz", "pz", "zcoord", "zcoordinate", "zvalue", "zmeas", "measz", "zpos"},
    "t": {"t", "time", "timestamp", "times", "datetime", "date", "epoch", "timesec", "ts", "clock",
          "controllertime", "measurementtime", "utc", "stamp", "timestampiso", "timeiso", "datetimeutc"},
    "status": {"status", "flag", "flags", "state", "quality", "valid", "statuscode", "error", "errorcode",
               "result", "measstatus"},
    "name": {"collection", "group", "point", "pointname", "name", "id", "label", "target", "object",
             "pointid", "index", "no", "nr", "number"},
}
OK_STATUS = {"", "ok", "good", "valid", "true", "yes", "measured", "0", "success", "allok", "esrsallok", "1ok"}
_LOST = {"", "nan", "-", "--", "---", "n/a", "na", "none", "null", "lost", "invalid", "#n/a", "inf", "-inf"}
ROLES = ("x", "y", "z", "t", "status", "name", "skip")
_ALLOWED = ("allowed: comment lines starting with // or #, one point a row with its fields separated by "
            "',', ';', tab or spaces, numbers with '.' or ',' as decimal mark, an optional status flag")


@dataclass(frozen=True)
class TrackerData:
    """One export, every data row (n rows).

    Attributes:
        time: (n,) s on the export's clock relative to the first row (NaN if a row has none).
        position: (n, 3) mm in the tracker's frame (NaN on lost-beam rows).
        status: (n,) ``ok`` or the flag found (``no coordinates`` for lost rows without one).
        source_time: (n,) the time token as found, or None.
        line: (n,) 1-based line numbers in the file.
        source_file, format (``sa-ascii``, ``csv``, ``tum``), delimiter (``,``, ``;``, ``tab``,
        ``space``), decimal (``.``/``,``), units (of the file) and units_source (``header``,
        ``option``, ``trial``, ``magnitude``), time_source (``epoch``/``seconds``, ``ms``,
        ``iso8601``, ``format:…``, ``rate``), rate_hz (given, or 1/median step), columns (role per
        column), first_source_time (the first row's time token).
    """

    time: np.ndarray
    position: np.ndarray
    status: tuple[str, ...]
    source_time: tuple[str | None, ...]
    line: np.ndarray
    source_file: str
    format: str
    delimiter: str
    decimal: str
    units: str
    units_source: str
    time_source: str
    rate_hz: float
    columns: tuple[str, ...]
    first_source_time: str | None

    @property
    def ok(self) -> np.ndarray:
        """(n,) bool: good rows (status ok, finite coordinates and time)."""
        st = np.array([s == "ok" for s in self.status], dtype=bool)
        return st & np.all(np.isfinite(self.position), axis=1) & np.isfinite(self.time)

    @property
    def dropped(self) -> int:
        """Rows that are not good (flagged or lost beam)."""
        return int(self.ok.size - np.count_nonzero(self.ok))


# -- small parsers -------------------------------------------------------------------------
def _norm_name(name: str) -> tuple[str, str | None]:
    """Column name -> (key, unit or None): ``'X (mm)'`` -> ``('x', 'mm')``, ``'t_s'`` -> ``('t', 's')``."""
    n = name.strip().strip('"').strip("'").lower()
    unit = None
    m = re.search(r"[\(\[]\s*([a-zµ]+)\s*[\)\]]", n)
    if m:
        unit = m.group(1)
        n = (n[: m.start()] + n[m.end():]).strip()
    m = re.match(r"^(.*?)[ _](mm|cm|m|in|s|ms)$", n)
    if m and m.group(1):
        n, unit = m.group(1), m.group(2)
    return re.sub(r"[^a-z0-9]", "", n), unit


def _role_of(name: str) -> str:
    key, _ = _norm_name(name)
    for role, names in _ALIASES.items():
        if key in names:
            return role
    return "skip"


def _is_status_ok(tok: str) -> bool:
    return re.sub(r"[^a-z0-9]", "", tok.strip().lower()) in OK_STATUS


def _to_float(tok: str, decimal: str) -> float:
    s = tok.strip().strip('"')
    if decimal == ",":
        s = s.replace(".", "").replace(",", ".") if s.count(",") == 1 and s.count(".") >= 1 else s.replace(",", ".")
    return float(s)


def _parse_iso(tok: str) -> float:
    s = tok.strip().strip('"')
    if not re.match(r"^\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}", s):
        raise ValueError("not ISO 8601")
    s = s.replace(",", ".")
    d = _dt.datetime.fromisoformat(s)
    if d.tzinfo is None:
        d = d.replace(tzinfo=_dt.timezone.utc)
    return d.timestamp()


def _parse_clock(tok: str) -> float:
    """``HH:MM:SS(.fff)`` -> seconds of the day."""
    m = re.match(r"^(\d{1,2}):(\d{2}):(\d{2}(?:[.,]\d+)?)$", tok.strip())
    if not m:
        raise ValueError("not HH:MM:SS")
    return int(m.group(1)) * 3600 + int(m.group(2)) * 60 + float(m.group(3).replace(",", "."))


def _parse_time_format(tok: str, fmt: str) -> float:
    d = _dt.datetime.strptime(tok.strip().strip('"'), fmt)
    if d.tzinfo is None:
        d = d.replace(tzinfo=_dt.timezone.utc)
    if d.year == 1900:  # time of day only
        return d.hour * 3600 + d.minute * 60 + d.second + d.microsecond * 1e-6
    return d.timestamp()


def _is_number(tok: str, decimal: str) -> bool:
    try:
        _to_float(tok, decimal)
        return True
    except ValueError:
        return False


def _split(line: str, delim: str) -> list[str]:
    if delim == "space":
        return line.split()
    return [f.strip() for f in line.split("\t" if delim == "tab" else delim)]


def _detect_delimiter(lines: list[str]) -> str:
    sample = lines[:50]

    def most(ch: str) -> bool:  # a stray garbage line must not change the separator
        return sum(ch in ln for ln in sample) > 0.5 * len(sample)

    if most(";"):
        return ";"
    if most("\t"):
        return "tab"
    if most(","):
        # '1,5 2,5 3,5': whitespace-separated fields with decimal commas
        parts = [p.strip() for p in next(ln for ln in sample if "," in ln).split(",")]
        if any(re.match(r"^-?\d+\s+-?\d+$", p) for p in parts):
            return "space"
        return ","
    return "space"


def _detect_decimal(rows: list[list[str]], delim: str) -> str:
    if delim == ",":
        return "."
    for r in rows[:50]:
        for tok in r:
            if re.match(r"^[-+]?\d+,\d+$", tok.strip()):
                return ","
    return "."


# -- the reader ----------------------------------------------------------------------------
def _columns_from_option(spec: str, header: list[str] | None, nfields: int, src: str) -> list[str]:
    roles = ["skip"] * nfields
    spec = spec.strip()
    if "=" in spec:
        for part in spec.split(","):
            if not part.strip():
                continue
            if "=" not in part:
                raise TrackerFormatError(f"--columns: {part!r} is not role=column; use e.g. 'x=2,y=3,z=4,t=1'")
            role, col = (s.strip() for s in part.split("=", 1))
            role = "t" if role.lower() in ("t", "time") else role.lower()
            if role not in ROLES:
                raise TrackerFormatError(f"--columns: unknown role {role!r}; allowed: {', '.join(ROLES)}")
            if col.isdigit():
                idx = int(col) - 1
            elif header is not None and col.lower() in [h.lower() for h in header]:
                idx = [h.lower() for h in header].index(col.lower())
            else:
                raise TrackerFormatError(f"--columns: no column {col!r} in {src} (give a 1-based index"
                                         f"{' or one of ' + ', '.join(header) if header else ''})")
            if not 0 <= idx < nfields:
                raise TrackerFormatError(f"--columns: column {col} is out of range; {src} has {nfields} columns")
            if roles[idx] != "skip":
                raise TrackerFormatError(f"--columns: column {col} is given two roles ({roles[idx]} and {role}); "
                                         "give each column one role")
            roles[idx] = role
    else:
        given = [s.strip().lower() for s in spec.split(",")]
        if len(given) > nfields:
            raise TrackerFormatError(f"--columns names {len(given)} columns but {src} has {nfields}")
        for i, g in enumerate(given):
            g = {"-": "skip", "_": "skip", "time": "t", "": "skip"}.get(g, g)
            if g not in ROLES:
                raise TrackerFormatError(f"--columns: unknown role {g!r}; allowed: {', '.join(ROLES)} or -")
            roles[i] = g
    for r in ("x", "y", "z"):
        if roles.count(r) != 1:
            raise TrackerFormatError(f"--columns must name exactly one {r} column (got {roles.count(r)})")
    return roles


def _infer_roles(rows: list[list[str]], decimal: str, src: str, lines: list[int]) -> list[str]:
    """Roles from the data alone: leading text = names, 3 numbers = x y z (a 4th increasing one
    at either end = time), trailing text = ISO time or status."""
    n = len(rows[0])
    kinds = []
    for j in range(n):
        toks = [r[j] for r in rows if r[j].strip().lower() not in _LOST]
        if toks and all(_is_number(tk, decimal) for tk in toks):
            kinds.append("num")
        elif toks and all(_safe(_parse_iso, tk) or _safe(_parse_clock, tk) for tk in toks):
            kinds.append("time")
        else:
            kinds.append("text")
    nums = [j for j, k in enumerate(kinds) if k == "num"]
    roles = ["skip"] * n
    for j, k in enumerate(kinds):
        if k == "time":
            roles[j] = "t"
    if len(nums) == 4 and "t" not in roles:
        def increasing(j: int) -> bool:
            v = np.array([_to_float(r[j], decimal) for r in rows if _is_number(r[j], decimal)])
            return v.size > 2 and bool(np.all(np.diff(v) > 0))
        if increasing(nums[0]):
            roles[nums[0]] = "t"
            nums = nums[1:]
        elif increasing(nums[3]):
            roles[nums[3]] = "t"
            nums = nums[:3]
    if len(nums) != 3:
        raise TrackerFormatError(
            f"{src}:{lines[0]}: cannot tell which of the {len(nums)} numeric columns are x, y, z"
            f"{' and time' if len(nums) > 3 else ''}; name them with --columns (e.g. 'name,x,y,z,t')"
        )
    for r, j in zip("xyz", nums):
        roles[j] = r
    first = nums[0]
    for j, k in enumerate(kinds):
        if k == "text":
            roles[j] = "name" if j < first else "status"
    return roles


def _safe(fn, tok: str) -> bool:
    try:
        fn(tok)
        return True
    except (ValueError, TypeError):
        return False


def read_tracker(path: str | os.PathLike, *, columns: str | None = None, units: str | None = None,
                 time_format: str | None = None, rate_hz: float = 15.0, delimiter: str | None = None,
                 decimal: str | None = None, expected_extent_mm: float | None = None) -> TrackerData:
    """Read a tracker export; see the module docstring. ``rate_hz`` applies without time stamps."""
    p = Path(path)
    src = str(path)
    if not p.is_file():
        raise TrackerFormatError(f"{src}: no such file")
    if units is not None and units not in UNIT_TO_MM:
        raise TrackerFormatError(f"--units {units!r}: allowed: {', '.join(UNIT_TO_MM)}")
    if not rate_hz > 0:
        raise TrackerFormatError(f"--rate must be > 0 Hz, got {rate_hz}")
    raw = p.read_bytes()
    if b"\x00" in raw[:4096]:
        raise TrackerFormatError(f"{src}: is a binary file, not a text export ({_ALLOWED})")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    header_units = None
    header_names: list[str] | None = None
    fmt = "csv"
    data: list[tuple[int, str]] = []
    comments: list[str] = []
    for no, ln in enumerate(text.splitlines(), start=1):
        s = ln.strip()
        if not s:
            continue
        if s.startswith("//") or s.startswith("#"):
            c = s.lstrip("/#").strip()
            comments.append(c)
            if "spatialanalyzer" in c.lower().replace(" ", "") or c.upper().startswith("AXES"):
                fmt = "sa-ascii"
            m = re.search(r"\(\s*(mm|cm|m|in|inch|inches|meters?|metres?|millimet(?:er|re)s?)\s*\)\s*$", c, re.I)
            if c.upper().startswith("AXES") and m:
                header_units = _UNIT_WORDS[m.group(1).lower()]
            continue
        data.append((no, s))
    if not data:
        raise TrackerFormatError(f"{src}: no data rows ({_ALLOWED})")
    delim = delimiter or _detect_delimiter([s for _, s in data[:51]])
    if delim == " ":
        delim = "space"
    if delim == "\t":
        delim = "tab"
    if delim not in (",", ";", "tab", "space"):
        raise TrackerFormatError(f"--separator {delim!r}: allowed: ',', ';', tab, space")
    # a column-name line: the first data row if it has x/y/z names, else a comment that has them
    first = _split(data[0][1], delim)
    second = _split(data[1][1], delim) if len(data) > 1 else []
    named = sum(_role_of(tk) in ("x", "y", "z") for tk in first) == 3
    textual = not any(_is_number(tk, ".") or _is_number(tk, ",") for tk in first) and \
        sum(_is_number(tk, ".") or _is_number(tk, ",") for tk in second) >= 3
    if (named or textual) and not all(_is_number(tk, ".") for tk in first):
        header_names = first
        data = data[1:]
    else:
        for c in comments:
            toks = _split(c, delim) if delim != "space" else re.split(r"[,\s]+", c.strip())
            if len(toks) >= 3 and sum(_role_of(tk) in ("x", "y", "z") for tk in toks) == 3:
                header_names = [tk for tk in toks if tk]
    if not data:
        raise TrackerFormatError(f"{src}: a header but no data rows")
    rows = [_split(s, delim) for _, s in data]
    lines = [no for no, _ in data]
    dec = decimal or _detect_decimal(rows, delim)
    widths = [len(r) for r in rows]
    nf = max(set(widths), key=widths.count)
    if header_names is not None and len(header_names) != nf and columns is None:
        # SA headers list names for the point columns only when a time column is appended
        if len(header_names) > nf:
            header_names = None
    for r, no, (_, s) in zip(rows, lines, data):
        if len(r) != nf:
            raise TrackerFormatError(
                f"{src}:{no}: expected {nf} fields like the other rows, found {len(r)}: {s[:60]!r} ({_ALLOWED})"
            )
    if columns:
        roles = _columns_from_option(columns, header_names, nf, src)
    elif header_names is not None:
        roles = [_role_of(h) for h in header_names] + ["skip"] * (nf - len(header_names))
        missing = [r for r in "xyz" if r not in roles]
        if missing:
            raise TrackerFormatError(f"{src}: no {', '.join(missing)} column among {header_names}; use --columns")
        if len(header_names) < nf and "t" not in roles:
            extra = _infer_extra(rows, dec, len(header_names))
            roles[len(header_names):] = extra
    else:
        roles = _infer_roles(rows, dec, src, lines)
    # units
    col_units = {}
    if header_names is not None:
        for h, r in zip(header_names, roles):
            col_units[r] = _norm_name(h)[1]
    name_unit = col_units.get("x")
    if name_unit in ("s", "ms"):
        name_unit = None
    if units is not None:
        unit, unit_src = units, "option"
    elif header_units is not None:
        unit, unit_src = header_units, "header"
    elif name_unit is not None and _UNIT_WORDS.get(name_unit):
        unit, unit_src = _UNIT_WORDS[name_unit], "header"
    elif [c.lower().split() for c in comments][:1] == [["t", "x", "y", "z", "qx", "qy", "qz", "qw"]]:
        unit, unit_src, fmt = "m", "header", "tum"
    else:
        unit, unit_src = None, None
    ix, iy, iz = roles.index("x"), roles.index("y"), roles.index("z")
    it = roles.index("t") if "t" in roles else None
    ist = roles.index("status") if "status" in roles else None
    n = len(rows)
    pos = np.full((n, 3), np.nan)
    status: list[str] = []
    stimes: list[str | None] = []
    traw = np.full(n, np.nan)
    tparse = None
    tsource = "rate"
    for k, (r, no) in enumerate(zip(rows, lines)):
        flag = "ok"
        if ist is not None and not _is_status_ok(r[ist]):
            flag = r[ist].strip().strip('"') or "flagged"
        vals = []
        lost = False
        for j in (ix, iy, iz):
            tok = r[j].strip().strip('"')
            if tok.lower() in _LOST:
                lost = True
                continue
            try:
                vals.append(_to_float(tok, dec))
            except ValueError:
                raise TrackerFormatError(
                    f"{src}:{no}: {roles[j]} is {tok!r}, not a number (decimal mark {dec!r}); "
                    f"lost points may be empty, nan or --- ({_ALLOWED})"
                ) from None
        if lost:
            flag = flag if flag != "ok" else "no coordinates"
        else:
            pos[k] = vals
        status.append(flag)
        if it is not None:
            tok = r[it].strip().strip('"')
            stimes.append(tok or None)
            if tok and tok.lower() not in _LOST:
                if tparse is None:
                    tparse, tsource = _pick_time_parser(tok, time_format, dec, col_units.get("t"), src, no)
                try:
                    traw[k] = tparse(tok)
                except ValueError:
                    raise TrackerFormatError(
                        f"{src}:{no}: time stamp {tok!r} does not match the column's format ({tsource}); "
                        "allowed: seconds, ISO 8601, or give --time-format (e.g. '%d.%m.%Y %H:%M:%S.%f')"
                    ) from None
        else:
            stimes.append(None)
    if it is not None and np.isfinite(traw).any():
        finite = np.nonzero(np.isfinite(traw))[0]
        steps = np.diff(traw[finite])
        bad = np.nonzero(steps < 0)[0]
        if bad.size:
            no = lines[finite[bad[0] + 1]]
            raise TrackerFormatError(f"{src}:{no}: time goes backwards ({stimes[finite[bad[0] + 1]]} after "
                                     f"{stimes[finite[bad[0]]]}); rows must be in time order")
        t = traw - traw[finite[0]]
        rate = float(1.0 / np.median(steps)) if steps.size and np.median(steps) > 0 else rate_hz
        first_tok = stimes[finite[0]]
    else:
        t = np.arange(n) / rate_hz
        rate = float(rate_hz)
        tsource = "rate"
        first_tok = None
    good = np.all(np.isfinite(pos), axis=1)
    if not good.any():
        raise TrackerFormatError(f"{src}: no row has coordinates")
    if unit is None:
        unit, unit_src = _guess_units(pos[good], expected_extent_mm)
    pos = pos * UNIT_TO_MM[unit]
    return TrackerData(
        time=t, position=pos, status=tuple(status), source_time=tuple(stimes), line=np.array(lines),
        source_file=src, format=fmt, delimiter=delim, decimal=dec, units=unit, units_source=unit_src,
        time_source=tsource, rate_hz=rate, columns=tuple(roles), first_source_time=first_tok,
    )


def _infer_extra(rows: list[list[str]], decimal: str, start: int) -> list[str]:
    """Roles of trailing columns a header did not name: a time stamp or a status."""
    out = []
    for j in range(start, len(rows[0])):
        toks = [r[j] for r in rows if r[j].strip()]
        if toks and all(_is_number(tk, decimal) or _safe(_parse_iso, tk) or _safe(_parse_clock, tk) for tk in toks) \
                and not all(_is_status_ok(tk) for tk in toks):
            out.append("t" if "t" not in out else "skip")
        else:
            out.append("status")
    return out


def _pick_time_parser(tok: str, time_format: str | None, dec: str, unit: str | None, src: str, no: int):
    if time_format:
        try:
            _parse_time_format(tok, time_format)
        except ValueError as exc:
            raise TrackerFormatError(f"{src}:{no}: time stamp {tok!r} does not match --time-format {time_format!r}: {exc}") from None
        return (lambda s: _parse_time_format(s, time_format)), f"format:{time_format}"
    if _is_number(tok, dec):
        scale = 1e-3 if unit == "ms" else 1.0
        if unit != "ms" and abs(_to_float(tok, dec)) > 1e11:  # epoch milliseconds
            scale = 1e-3
        return (lambda s: _to_float(s, dec) * scale), ("ms" if scale == 1e-3 else "seconds")
    if _safe(_parse_iso, tok):
        return _parse_iso, "iso8601"
    if _safe(_parse_clock, tok):
        return _parse_clock, "hh:mm:ss"
    raise TrackerFormatError(
        f"{src}:{no}: cannot read the time stamp {tok!r}; allowed: seconds, ISO 8601 "
        "(2024-03-05T14:22:01.250Z), HH:MM:SS.fff, or name the format with --time-format"
    )


def _guess_units(pos_mm_or_m: np.ndarray, expected_extent_mm: float | None) -> tuple[str, str]:
    extent = float(np.max(np.ptp(pos_mm_or_m, axis=0)))
    if expected_extent_mm is not None and expected_extent_mm > 0 and extent > 0:
        ratios = {u: abs(np.log(extent * f / expected_extent_mm)) for u, f in UNIT_TO_MM.items()}
        return min(ratios, key=ratios.get), "trial"
    mag = float(np.max(np.abs(pos_mm_or_m)))
    return ("m", "magnitude") if mag < 20.0 and extent < 5.0 else ("mm", "magnitude")


# -- writers -------------------------------------------------------------------------------
def write_csv(path: str | os.PathLike, t: np.ndarray, position_mm: np.ndarray, status: list[str] | tuple[str, ...],
              source_time: list | tuple | None = None) -> None:
    """CSV with header ``t_s,x_mm,y_mm,z_mm,status,source_time`` (every row, flags kept)."""
    out = ["t_s,x_mm,y_mm,z_mm,status,source_time"]
    st = source_time if source_time is not None else [None] * len(t)
    for ti, p, s, so in zip(t, position_mm, status, st):
        s_txt = str(s).replace(",", " ")
        so_txt = "" if so is None else str(so).replace(",", " ")
        out.append(f"{ti:.6f},{p[0]:.6f},{p[1]:.6f},{p[2]:.6f},{s_txt},{so_txt}")
    atomic_write_text(path, "\n".join(out) + "\n")


def write_tum(path: str | os.PathLike, t: np.ndarray, position_mm: np.ndarray, ok: np.ndarray | None = None) -> None:
    """TUM trajectory ``t x y z qx qy qz qw`` (s, metres; identity orientation), good rows only."""
    keep = np.ones(len(t), dtype=bool) if ok is None else np.asarray(ok, dtype=bool)
    out = ["# t x y z qx qy qz qw"]
    for ti, p in zip(np.asarray(t)[keep], np.asarray(position_mm)[keep] / 1000.0):
        out.append(f"{ti:.6f} {p[0]:.9f} {p[1]:.9f} {p[2]:.9f} 0 0 0 1")
    atomic_write_text(path, "\n".join(out) + "\n")


def write_export(path: str | os.PathLike, t: np.ndarray, position_mm: np.ndarray, status, source_time=None) -> str:
    """Write by extension: ``.csv`` -> :func:`write_csv`; ``.tum``/``.txt`` -> :func:`write_tum`.
    Returns the format written."""
    ext = Path(path).suffix.lower()
    if ext == ".csv":
        write_csv(path, t, position_mm, status, source_time)
        return "csv"
    if ext in (".tum", ".txt"):
        ok = np.array([s == "ok" for s in status]) & np.all(np.isfinite(position_mm), axis=1)
        write_tum(path, t, position_mm, ok)
        return "tum"
    raise TrackerFormatError(f"--export {path}: unknown extension {ext!r}; allowed: .csv, .tum, .txt (TUM)")
