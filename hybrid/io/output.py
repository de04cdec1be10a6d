"""Run output: VTU snapshots, a ParaView PVD collection, ``history.csv`` and provenance.

A run folder made by :class:`RunWriter` looks like::

    out_dir/
      NAME.pvd                   ParaView collection: one DataSet per snapshot (time, part, file)
      snapshots/NAME_00000.vtu   meshio VTU (binary, zlib); particles are vertex cells
      history.csv                step,time,dt,<totals...>, one row per call, full precision
      case.toml, summary.json    written by the caller through RunWriter.write_text

Every VTU carries in its ``FieldData``: ``TimeValue`` (Float64, the ParaView convention),
``step`` (Int64) and one ``provenance.<key>`` array per provenance entry, holding the UTF-8 bytes
of the value as UInt8 (meshio cannot write field data to VTU and cannot read VTK ``String``
arrays, so the arrays are inserted by this module and :func:`read_vtu` decodes them back to str).

Snapshots, the PVD and text files are written atomically: to a temporary file in the same folder,
flushed and fsynced, then ``os.replace``d over the target, so an interrupted run never leaves a
half-written file (a leftover ``.*.tmp`` file at most, removed by the next RunWriter there).
``history.csv`` is append-only instead (rewriting it at every step would cost O(steps^2)):
each row goes to the file in one unbuffered ``write`` call, so a killed run leaves whole rows
(:func:`read_history` would still ignore a torn last line). A writer made with ``resume``
(a restart from a checkpoint) keeps the snapshots and history rows up to the checkpoint and
removes those written after it.

A hybrid run writes its cells and its particles as two *parts* of the same collection
(``snapshot(..., part="cells")`` and ``snapshot(..., part="particles")`` at the same time);
ParaView loads them as one multiblock data set.
"""
from __future__ import annotations

import math
import os
import re
import secrets
import shutil
from pathlib import Path
from typing import Callable, NamedTuple
from xml.etree import ElementTree as ET
from xml.sax.saxutils import quoteattr

import meshio
import numpy as np

from hybrid import __version__
from hybrid.errors import CaseError, HybridError


class OutputError(HybridError, ValueError):
    """Data handed to the writer cannot be written (wrong shape, bad name, closed writer)."""


class Resume(NamedTuple):
    """Where a restarted run picks up its output: the PVD entries and snapshots per part
    written up to the checkpoint, and the checkpoint's step (history rows after it go)."""

    entries: list
    counts: dict
    step: int


class Snapshot(NamedTuple):
    """One VTU read back by :func:`read_vtu`.

    points     : float64 (N, 3)
    cells      : list of (meshio cell type, int connectivity (ncells_block, nodes))
    cell_data  : name -> array over all cells, blocks concatenated in order
    point_data : name -> array (N, ...)
    field_data : ``TimeValue`` -> float, ``step`` -> int, ``provenance`` -> dict[str, str],
                 any other field array as read by meshio
    """

    points: np.ndarray
    cells: list[tuple[str, np.ndarray]]
    cell_data: dict[str, np.ndarray]
    point_data: dict[str, np.ndarray]
    field_data: dict


class CollectionEntry(NamedTuple):
    """One ``<DataSet>`` of a PVD file."""

    time: float
    part: int
    name: str  # part name, "" for the default part
    path: Path


_NAME = re.compile(r"[A-Za-z0-9_.-]+")
_TMP_SUFFIX = ".tmp"
_PROVENANCE_PREFIX = "provenance."


# ----------------------------------------------------------------------------- atomic files
def atomic_write(path: Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp)`` to fill a temporary file next to ``path``, then move it over ``path``.

    If ``write`` raises, the temporary file is removed and ``path`` is left untouched.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(6)}{_TMP_SUFFIX}")
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        try:
            os.replace(tmp, path)
        except OSError as e:  # name the file the user asked for, not the temporary one
            raise OSError(e.errno, e.strerror, str(path)) from e
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


# ----------------------------------------------------------------------------- VTU helpers
def _pad3(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(np.pad(a, ((0, 0), (0, 3 - a.shape[1]))))


def _field_array(name: str, a, n: int, dim: int, where: str) -> np.ndarray:
    if not _NAME.fullmatch(name):
        raise OutputError(f"{where} field name {name!r}: use letters, digits, '_', '.', '-'")
    a = np.asarray(a)
    if a.dtype == np.bool_:
        a = a.astype(np.uint8)
    elif a.dtype.kind == "f":
        a = a.astype(np.float64, copy=False)
    elif a.dtype.kind in "iu":
        a = a.astype(np.int64, copy=False)
    else:
        raise OutputError(f"{where} field {name!r}: dtype {a.dtype} is not bool, int or float")
    if a.ndim == 0 or a.shape[0] != n:
        raise OutputError(f"{where} field {name!r} has shape {a.shape}, expected ({n}, ...)")
    if a.ndim == 2 and a.shape[1] == dim and dim < 3:
        a = _pad3(a)  # a vector field: 3 components so that ParaView shows it as a vector
    return np.ascontiguousarray(a)


def _field_data_xml(t: float, step: int, provenance: dict[str, str]) -> str:
    def array(name: str, vtk_type: str, values: list[str]) -> str:
        return (f'<DataArray type="{vtk_type}" Name={quoteattr(name)} '
                f'NumberOfTuples="{len(values)}" format="ascii">\n{" ".join(values)}\n</DataArray>\n')

    parts = ["<FieldData>\n", array("TimeValue", "Float64", [repr(float(t))]),
             array("step", "Int64", [str(int(step))])]
    for key, value in provenance.items():
        parts.append(array(_PROVENANCE_PREFIX + key, "UInt8", [str(b) for b in value.encode()]))
    parts.append("</FieldData>\n")
    return "".join(parts)


def _write_vtu(tmp: Path, mesh: meshio.Mesh, field_xml: str) -> None:
    """meshio's VTU writer drops field data: write with meshio, then insert ``<FieldData>``
    right after ``<UnstructuredGrid>`` (streamed, so large snapshots are not held in memory)."""
    marker = b"<UnstructuredGrid>\n"
    raw = tmp.with_name(tmp.name + ".meshio")
    try:
        meshio.write(raw, mesh, file_format="vtu", binary=True, compression="zlib")
        with open(raw, "rb") as src, open(tmp, "wb") as dst:
            head = src.read(4096)
            k = head.find(marker)
            if k < 0:
                raise OutputError(f"unexpected VTU layout from meshio {meshio.__version__}")
            k += len(marker)
            dst.write(head[:k] + field_xml.encode() + head[k:])
            shutil.copyfileobj(src, dst, 1 << 20)
    finally:
        raw.unlink(missing_ok=True)


# ----------------------------------------------------------------------------- PVD
def _pvd_text(entries: list[CollectionEntry], root: Path) -> str:
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    for e in entries:
        name = f" name={quoteattr(e.name)}" if e.name else ""
        rel = e.path.relative_to(root).as_posix()
        lines.append(f'    <DataSet timestep="{e.time!r}" group="" part="{e.part}"{name} '
                     f"file={quoteattr(rel)}/>")
    lines += ["  </Collection>", "</VTKFile>", ""]
    return "\n".join(lines)


def _find_pvd(run_dir: Path) -> Path:
    run_dir = Path(run_dir)
    if run_dir.suffix == ".pvd" and run_dir.is_file():
        return run_dir
    if not run_dir.is_dir():
        raise CaseError(f"run folder {str(run_dir)!r} does not exist")
    found = sorted(run_dir.glob("*.pvd"))
    if len(found) != 1:
        what = "no .pvd file" if not found else f"{len(found)} .pvd files ({', '.join(p.name for p in found)})"
        raise CaseError(f"run folder {str(run_dir)!r} has {what}; pass the .pvd file itself")
    return found[0]


def read_collection(run_dir: Path) -> list[CollectionEntry]:
    """All ``<DataSet>`` entries of the PVD in ``run_dir`` (or of the .pvd path given), in file
    order, with paths resolved against the PVD's folder."""
    pvd = _find_pvd(run_dir)
    try:
        root = ET.parse(pvd).getroot()
    except ET.ParseError as err:
        raise CaseError(f"{str(pvd)!r} is not a valid PVD file: {err}") from None
    coll = root.find("Collection")
    if root.tag != "VTKFile" or root.get("type") != "Collection" or coll is None:
        raise CaseError(f"{str(pvd)!r} is not a ParaView collection (VTKFile type=\"Collection\")")
    entries = []
    for ds in coll.iter("DataSet"):
        try:
            entries.append(CollectionEntry(float(ds.get("timestep", "0")), int(ds.get("part", "0")),
                                           ds.get("name", ""), pvd.parent / ds.attrib["file"]))
        except (KeyError, ValueError) as err:
            raise CaseError(f"{str(pvd)!r}: bad DataSet entry {ds.attrib}: {err}") from None
    return entries


def read_snapshots(run_dir: Path, part: str | None = None) -> list[tuple[float, Path]]:
    """``[(time, path), ...]`` of the snapshots listed in the run's PVD, in order; with ``part``,
    only that part's (``""`` is the default part)."""
    return [(e.time, e.path) for e in read_collection(run_dir) if part is None or e.name == part]


def read_vtu(path: Path) -> Snapshot:
    """Read a VTU with meshio; provenance arrays are decoded back to a ``dict[str, str]``.
    A PVTU (an MPI run's snapshot) is read as the concatenation of its pieces."""
    if Path(path).suffix == ".pvtu":
        from hybrid.io.pvtu import read_pvtu

        return read_pvtu(path)
    try:
        mesh = meshio.read(path, file_format="vtu")
    except (OSError, meshio.ReadError) as err:
        raise CaseError(f"cannot read snapshot {str(path)!r}: {err}") from None
    cells = [(block.type, block.data) for block in mesh.cells]
    cell_data = {k: (v[0] if len(v) == 1 else np.concatenate(v)) for k, v in mesh.cell_data.items()}
    field_data: dict = {"provenance": {}}
    for key, value in mesh.field_data.items():
        if key.startswith(_PROVENANCE_PREFIX):
            field_data["provenance"][key[len(_PROVENANCE_PREFIX):]] = (
                np.asarray(value, dtype=np.uint8).tobytes().decode())
        elif key == "TimeValue":
            field_data[key] = float(np.asarray(value).ravel()[0])
        elif key == "step":
            field_data[key] = int(np.asarray(value).ravel()[0])
        else:
            field_data[key] = value
    return Snapshot(mesh.points, cells, cell_data, dict(mesh.point_data), field_data)


def read_history(run_dir: Path) -> tuple[list[str], np.ndarray]:
    """``(names, rows)`` of ``run_dir/history.csv``: names = header columns, rows float64
    (nrows, ncols). A torn last line (run killed mid-write) is ignored."""
    path = Path(run_dir) / "history.csv"
    if not path.is_file():
        raise CaseError(f"no history.csv in {str(run_dir)!r}")
    lines = path.read_text(encoding="utf-8").split("\n")
    names = lines[0].split(",")
    complete = lines[1:-1]  # the text after the last newline is a torn row or empty
    rows = np.array([[float(v) for v in ln.split(",")] for ln in complete if ln], dtype=np.float64)
    return names, rows.reshape(-1, len(names))


# ----------------------------------------------------------------------------- writer
class RunWriter:
    """Writes one run's output folder. Use as a context manager, or call :meth:`close`.

    out_dir    : folder, created with ``snapshots/`` if needed. A fresh writer owns the folder's
                 ``NAME.pvd``, ``history.csv`` and ``snapshots/NAME_*.vtu``: stale ones from an
                 earlier run there are removed, so the folder always matches its PVD.
    provenance : str -> str stored in every VTU (``version`` defaults to the package version);
                 put package version, scheme, flux, kernel, case title, ... there.
    name       : base name of the PVD and the snapshots, default ``out_dir``'s name.
    """

    def __init__(self, out_dir: Path, provenance: dict[str, str], *, name: str | None = None,
                 resume: Resume | None = None):
        self.out_dir = Path(out_dir)
        if name is None:
            name = re.sub(r"[^A-Za-z0-9_.-]", "_", self.out_dir.resolve().name) or "run"
        self.name = name
        if not _NAME.fullmatch(self.name):
            raise OutputError(f"run name {self.name!r}: use letters, digits, '_', '.', '-'")
        for key, value in provenance.items():
            if not (isinstance(key, str) and _NAME.fullmatch(key) and isinstance(value, str)):
                raise OutputError(f"provenance entry {key!r}: {value!r} must be str -> str, "
                                  "key of letters, digits, '_', '.', '-'")
        self.provenance = {"version": __version__, **provenance}
        self.snapshot_dir = self.out_dir / "snapshots"
        self.pvd_path = self.out_dir / f"{self.name}.pvd"
        self.history_path = self.out_dir / "history.csv"
        try:
            self.snapshot_dir.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise CaseError(f"output folder '{self.out_dir}': cannot create it "
                            f"({err.strerror or err})") from None
        self._entries: list[CollectionEntry] = []
        self._parts: dict[str, int] = {}  # part name -> part index, in order of first use
        self._counts: dict[str, int] = {}
        self._history = None
        self._history_names: list[str] | None = None
        self._closed = False
        if resume is None:
            self._remove_stale()
        else:
            self._resume(resume)

    def _remove_stale(self) -> None:
        series = re.compile(re.escape(self.name) + r"(_[A-Za-z0-9_-]+)?_\d{5,}\.vtu")
        for p in self.snapshot_dir.iterdir():
            if series.fullmatch(p.name) or (p.name.startswith(".") and p.name.endswith(_TMP_SUFFIX)):
                p.unlink()
        for p in self.out_dir.iterdir():
            if p.name.startswith(".") and p.name.endswith(_TMP_SUFFIX):
                p.unlink()
        self.pvd_path.unlink(missing_ok=True)
        self.history_path.unlink(missing_ok=True)

    def _resume(self, resume: Resume) -> None:
        """Keep what the checkpoint lists; remove snapshots and history rows made after it."""
        self._entries = list(resume.entries)
        for e in self._entries:
            self._parts.setdefault(e.name, e.part)
        self._counts = dict(resume.counts)
        series = re.compile(re.escape(self.name) + r"(?:_([A-Za-z0-9-]+))?_(\d{5,})\.vtu")
        for p in self.snapshot_dir.iterdir():
            m = series.fullmatch(p.name)
            if (m and int(m.group(2)) >= self._counts.get(m.group(1) or "", 0)) or (
                    p.name.startswith(".") and p.name.endswith(_TMP_SUFFIX)):
                p.unlink()
        for p in self.out_dir.iterdir():
            if p.name.startswith(".") and p.name.endswith(_TMP_SUFFIX):
                p.unlink()
        atomic_write_text(self.pvd_path, _pvd_text(self._entries, self.out_dir))
        if self.history_path.is_file():
            lines = self.history_path.read_text(encoding="utf-8").split("\n")
            keep = [ln for ln in lines[1:-1] if ln and int(ln.split(",", 1)[0]) <= resume.step]
            atomic_write_text(self.history_path, "\n".join([lines[0], *keep, ""]))
            self._history_names = lines[0].split(",")[3:]
            self._history = open(self.history_path, "ab", buffering=0)

    def _check_open(self) -> None:
        if self._closed:
            raise OutputError(f"RunWriter for {str(self.out_dir)!r} is closed")

    # -- snapshots
    def snapshot(self, t: float, step: int, points: np.ndarray,
                 cells: list[tuple[str, np.ndarray]] | None = None,
                 cell_data: dict[str, np.ndarray] | None = None,
                 point_data: dict[str, np.ndarray] | None = None,
                 *, part: str | None = None) -> Path:
        """Write ``snapshots/NAME[_part]_%05d.vtu`` and rewrite ``NAME.pvd``; return the VTU path.

        points     : (N, dim) or (N,) coordinates, dim <= 3, padded to 3 components
        cells      : [(meshio cell type, connectivity (ncells, nodes)), ...]; ``None`` means
                     one ``vertex`` cell per point (particles)
        cell_data  : name -> array over all cells (blocks concatenated in order)
        point_data : name -> array over points (particles' fields)
        part       : name of this part for multi-part runs (e.g. "cells", "particles")

        Fields of shape (n, dim) with dim < 3 are taken as vectors and padded to 3 components;
        pass scalars as (n,). bool fields are stored as UInt8.
        """
        self._check_open()
        part_name = "" if part is None else part
        if part_name and not re.fullmatch(r"[A-Za-z0-9-]+", part_name):
            raise OutputError(f"part name {part!r}: use letters, digits, '-'")
        index = self._parts.get(part_name, len(self._parts))
        count = self._counts.get(part_name, 0)
        stem = f"{self.name}_{part_name}" if part_name else self.name
        path = self.write_vtu(self.snapshot_dir / f"{stem}_{count:05d}.vtu", t, step, points,
                              cells, cell_data, point_data)
        self._parts.setdefault(part_name, index)
        self._counts[part_name] = count + 1
        self._entries.append(CollectionEntry(float(t), index, part_name, path))
        self._write_pvd()
        return path

    def _write_pvd(self) -> None:
        """Rewrite ``NAME.pvd`` with the entries so far."""
        atomic_write_text(self.pvd_path, _pvd_text(self._entries, self.out_dir))

    def write_vtu(self, path: Path, t: float, step: int, points: np.ndarray,
                  cells: list[tuple[str, np.ndarray]] | None = None,
                  cell_data: dict[str, np.ndarray] | None = None,
                  point_data: dict[str, np.ndarray] | None = None) -> Path:
        """Write one VTU (arguments as :meth:`snapshot`) to ``path`` atomically, without
        listing it in the collection (e.g. the offending state of a failed run); returns the
        path written."""
        t = float(t)
        if not math.isfinite(t):
            raise OutputError(f"snapshot time {t!r} is not finite")
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim == 1:
            pts = pts[:, None]
        if pts.ndim != 2 or not 1 <= pts.shape[1] <= 3:
            raise OutputError(f"points have shape {pts.shape}, expected (N, dim) with dim in 1..3")
        npts, dim = pts.shape
        if cells is None:
            blocks = [meshio.CellBlock("vertex", np.arange(npts, dtype=np.int64)[:, None])]
        else:
            blocks = []
            for cell_type, conn in cells:
                conn = np.asarray(conn, dtype=np.int64)
                if conn.ndim != 2:
                    raise OutputError(f"{cell_type} connectivity has shape {conn.shape}, expected 2D")
                if conn.size and (conn.min() < 0 or conn.max() >= npts):
                    raise OutputError(f"{cell_type} connectivity refers to points outside 0..{npts - 1}")
                blocks.append(meshio.CellBlock(cell_type, np.ascontiguousarray(conn)))
        ncells = sum(len(b.data) for b in blocks)
        offsets = np.cumsum([0] + [len(b.data) for b in blocks])
        cdata = {}
        for key, a in (cell_data or {}).items():
            a = _field_array(key, a, ncells, dim, "cell")
            cdata[key] = [a[offsets[k]:offsets[k + 1]] for k in range(len(blocks))]
        pdata = {key: _field_array(key, a, npts, dim, "point") for key, a in (point_data or {}).items()}

        mesh = meshio.Mesh(_pad3(pts), blocks, point_data=pdata, cell_data=cdata)
        field_xml = _field_data_xml(t, step, self.provenance)
        return atomic_write(path, lambda tmp: _write_vtu(tmp, mesh, field_xml))

    # -- history
    def history(self, step: int, t: float, dt: float, totals, names: list[str]) -> None:
        """Append ``step,t,dt,totals...`` to ``history.csv`` (header written with the first row;
        floats with ``repr`` so they read back bit for bit), in one unbuffered write."""
        self._check_open()
        names = list(names)
        totals = np.asarray(totals, dtype=np.float64).ravel()
        if len(totals) != len(names):
            raise OutputError(f"history: {len(totals)} totals for {len(names)} names")
        if self._history_names is None:
            bad = [n for n in names if not n or any(c in n for c in ',\n\r"')]
            if bad:
                raise OutputError(f"history column names {bad} must be non-empty, without , \" or newlines")
            self._history_names = names
        elif names != self._history_names:
            raise OutputError(f"history columns changed from {self._history_names} to {names}")
        if self._history is None:
            self._history = open(self.history_path, "wb", buffering=0)
            self._history.write((",".join(["step", "time", "dt", *names]) + "\n").encode())
        row = [str(int(step)), repr(float(t)), repr(float(dt)), *(repr(float(v)) for v in totals)]
        self._history.write((",".join(row) + "\n").encode())  # one write: whole rows only

    # -- other files
    def write_text(self, name: str, text: str) -> Path:
        """Write ``out_dir/name`` atomically (e.g. the resolved ``case.toml``, ``summary.json``)."""
        rel = Path(name)
        if rel.is_absolute() or ".." in rel.parts or not rel.parts:
            raise OutputError(f"write_text: {name!r} must be a relative path inside the run folder")
        path = self.out_dir / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        return atomic_write_text(path, text)

    def resume_point(self, step: int) -> Resume:
        """What a checkpoint taken now stores to resume this output (``resume=``)."""
        return Resume(list(self._entries), dict(self._counts), int(step))

    @property
    def snapshots(self) -> list[tuple[float, Path]]:
        """``[(time, path), ...]`` written so far."""
        return [(e.time, e.path) for e in self._entries]

    def close(self) -> None:
        """Close ``history.csv``; further writes raise :class:`OutputError`. Idempotent."""
        if self._history is not None:
            self._history.close()
            self._history = None
        self._closed = True

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
