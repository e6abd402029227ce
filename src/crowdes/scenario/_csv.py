"""Reading the benchmark CSV for :meth:`CrowdScenario.from_csv`: a fast columnar path, a strict checker.

The fast path parses the numeric columns in C (pyarrow's CSV reader when pyarrow is installed,
else ``numpy.loadtxt``) and hands typed arrays to the same checks as every other constructor.
It accepts only files it reads exactly as the strict row-by-row checker would (ASCII numbers, no
quotes, no ``_``, one scene, integer columns within +-2**53 when read as floats...). On anything
else -- and whenever a check fails -- it gives up and the strict checker reads the file, so the
result and every error (file, line, column, value) are the strict checker's.
"""

from __future__ import annotations

import csv
import gzip
import io
import warnings
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from crowdes.errors import CrowdESError, DataFormatError

__all__ = ["fast_columns", "read_bytes", "strict_columns"]

_WANTED = ("scene", "agent_id", "agent_type", "frame", "x", "y")
_INTS = ("agent_id", "agent_type", "frame")
_FIELD_LIMIT = 131072  # the csv module's default field_size_limit: longer lines go to the strict path
_EXACT = 2.0**53


def read_bytes(p: Path) -> bytes:
    """The file's bytes, gunzipped for ``.gz`` or gzip magic; DataFormatError naming the file."""
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise DataFormatError(f"cannot read file: {exc.strerror}", path=p) from None
    if p.suffix == ".gz" or raw[:2] == b"\x1f\x8b":
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError, zlib.error) as exc:
            raise DataFormatError(f"not a valid gzip file: {exc}", path=p) from None
    return raw


def _check_complete(text: str, path: Path) -> None:
    """A file that does not end with a line break was cut in the middle of its last line."""
    if text and text[-1] not in "\r\n":
        line = text.count("\n") + 1
        raise DataFormatError(
            "the file ends in the middle of a line (no line break after the last line): truncated? "
            "(end the file with a newline if it is complete)", path=path, line=line,
        )


def strict_columns(raw: bytes, p: Path) -> dict[str, np.ndarray[Any, Any]]:
    """The strict row-by-row reader: string columns of the wanted names; every error names the line."""
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise DataFormatError(f"not UTF-8 text (byte {exc.start})", path=p) from None
    _check_complete(text, p)
    reader = csv.reader(io.StringIO(text))
    try:
        rows = list(reader)
    except csv.Error as exc:
        raise DataFormatError(f"malformed CSV: {exc}", path=p, line=reader.line_num + 1) from None
    while rows and not any(c.strip() for c in rows[-1]):
        rows.pop()
    if not rows:
        raise DataFormatError("empty file (no header, no rows)", path=p)
    header = [h.strip() for h in rows[0]]
    body = rows[1:]
    if not body:
        raise DataFormatError("file has a header but no data rows", path=p, line=1)
    width = len(header)
    for i, r in enumerate(body):
        if len(r) != width:
            raise DataFormatError(
                f"expected {width} fields like the header, found {len(r)}", path=p, line=i + 2
            )
    for name in ("agent_id", "frame", "x", "y"):
        if name not in header:
            raise DataFormatError(
                f"missing required column (header: {','.join(header)})", path=p, line=1, column=name
            )
    return {h: np.array([r[j].strip() for r in body]) for j, h in enumerate(header) if h in _WANTED}


def _header(raw: bytes) -> tuple[list[str], bytes] | None:
    """(stripped header names, body bytes) of a file the fast path may read, else None."""
    if raw[:3] == b"\xef\xbb\xbf":
        raw = raw[3:]
    if not raw.endswith(b"\n") or b'"' in raw or b"\r" in raw or len(raw) < 2:
        return None
    if not raw.isascii():
        try:
            raw.decode("utf-8")
        except UnicodeDecodeError:
            return None
    cut = raw.find(b"\n")
    header = [h.strip() for h in raw[:cut].decode("utf-8").split(",")]
    if len(set(header)) != len(header) or any(n not in header for n in ("agent_id", "frame", "x", "y")):
        return None
    body = raw[cut + 1:]
    if not body or body[:1] == b"\n" or b"\n\n" in body or b"_" in body:  # float() reads 1_0 as 10
        return None
    if len(body) > _FIELD_LIMIT:
        nl = np.flatnonzero(np.frombuffer(body, dtype=np.uint8) == 10)
        if int(np.diff(nl, prepend=-1).max()) > _FIELD_LIMIT:
            return None
    return header, body


def _by_pyarrow(header: list[str], body: bytes) -> dict[str, Any] | None:
    try:
        import pyarrow as pa
        import pyarrow.csv as pacsv
    except ImportError:
        return None
    keep = [h for h in header if h in _WANTED]
    types = {h: (pa.string() if h == "scene" else pa.int64() if h in _INTS else pa.float64()) for h in keep}
    try:
        table = pacsv.read_csv(
            io.BytesIO(body),
            read_options=pacsv.ReadOptions(column_names=header, use_threads=False),
            parse_options=pacsv.ParseOptions(ignore_empty_lines=False, quote_char=False),
            convert_options=pacsv.ConvertOptions(column_types=types, include_columns=keep, null_values=[],
                                                 strings_can_be_null=False, quoted_strings_can_be_null=False),
        )
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError, ValueError):
        return None
    out: dict[str, Any] = {}
    for h in keep:
        col = table.column(h)
        if h == "scene":
            uniq = {s.strip() for s in col.unique().to_pylist()}
            if len(uniq) != 1:
                return None
            out["scene"] = uniq.pop()
        else:
            out[h] = col.to_numpy()
    return out


def _by_numpy(header: list[str], body: bytes) -> dict[str, Any] | None:
    keep = [(j, h) for j, h in enumerate(header) if h in _WANTED and h != "scene"]
    dtype = np.dtype([(h, np.float64) for _, h in keep])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            table = np.loadtxt(io.BytesIO(body), delimiter=",", usecols=[j for j, _ in keep], dtype=dtype,
                               comments=None, ndmin=1, encoding="utf-8", quotechar=None)
    except (ValueError, Warning):
        return None
    out: dict[str, Any] = {}
    for _, h in keep:
        col = np.ascontiguousarray(table[h])
        if h in _INTS:
            if not (np.all(np.abs(col) < _EXACT) and np.all(col == np.round(col))):
                return None
            col = col.astype(np.int64)
        out[h] = col
    if "scene" in header:
        j = header.index("scene")
        lines = body.split(b"\n")[:-1]
        uniq = {line.split(b",")[j].strip() for line in lines}
        if len(uniq) != 1:
            return None
        out["scene"] = uniq.pop().decode("utf-8")
    return out


def fast_columns(raw: bytes) -> dict[str, Any] | None:
    """Typed columns (``scene`` a single str) of a plain file, or None: the strict path reads it."""
    head = _header(raw)
    if head is None:
        return None
    cols = _by_pyarrow(*head)
    return cols if cols is not None else _by_numpy(*head)


def fast_or_none(cls: Any, raw: bytes, p: Path, fps: float, coords: str) -> Any:
    """``cls.from_arrays`` on the fast columns, None when the fast path gives up or a check fails."""
    cols = fast_columns(raw)
    if cols is None:
        return None
    try:
        return cls.from_arrays(cols["agent_id"], cols["frame"], cols["x"], cols["y"],
                               agent_type=cols.get("agent_type"), fps=fps, scene=cols.get("scene"),
                               coords=coords, source=str(p))
    except CrowdESError:
        return None
