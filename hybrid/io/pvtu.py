"""Parallel VTU (PVTU): one index file naming the per-rank VTU pieces of a snapshot, with
the names, types and component counts of their arrays (the VTK XML format ParaView reads
as one data set). ``read_pvtu`` reads the pieces back as one ``Snapshot``.
"""
from __future__ import annotations

from pathlib import Path
from xml.etree import ElementTree as ET
from xml.sax.saxutils import quoteattr

import numpy as np

from hybrid.errors import CaseError

_VTK_TYPES = {"f": "Float64", "i": "Int64", "u": "UInt8", "b": "UInt8"}


def _array_line(name: str, a: np.ndarray) -> str:
    a = np.asarray(a)
    ncomp = 1 if a.ndim == 1 else int(np.prod(a.shape[1:]))
    return (f'      <PDataArray type="{_VTK_TYPES[a.dtype.kind]}" Name={quoteattr(name)} '
            f'NumberOfComponents="{ncomp}"/>')


def pvtu_text(pieces: list[str], cell_data: dict, point_data: dict | None) -> str:
    """The PVTU index of ``pieces`` (file names relative to it), whose arrays are those of
    ``cell_data`` / ``point_data`` (name -> array of one piece, as the VTU holds it)."""
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="PUnstructuredGrid" version="0.1" byte_order="LittleEndian" '
             'header_type="UInt32">',
             '  <PUnstructuredGrid GhostLevel="0">']
    if point_data:
        lines += ["    <PPointData>", *(_array_line(k, v) for k, v in point_data.items()),
                  "    </PPointData>"]
    if cell_data:
        lines += ["    <PCellData>", *(_array_line(k, v) for k, v in cell_data.items()),
                  "    </PCellData>"]
    lines += ['    <PPoints>', '      <PDataArray type="Float64" NumberOfComponents="3"/>',
              '    </PPoints>']
    lines += [f"    <Piece Source={quoteattr(p)}/>" for p in pieces]
    lines += ["  </PUnstructuredGrid>", "</VTKFile>", ""]
    return "\n".join(lines)


def pieces_of(path: Path) -> list[Path]:
    """The piece files a PVTU names, resolved against its folder."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as err:
        raise CaseError(f"cannot read {str(path)!r} as a PVTU file: {err}") from None
    grid = root.find("PUnstructuredGrid")
    if root.tag != "VTKFile" or grid is None:
        raise CaseError(f"{str(path)!r} is not a PVTU file (VTKFile type=\"PUnstructuredGrid\")")
    return [Path(path).parent / p.attrib["Source"] for p in grid.iter("Piece")]


def read_pvtu(path: Path):
    """All pieces of a PVTU as one ``Snapshot`` (points and cells concatenated in piece
    order; field data of the first piece)."""
    from hybrid.io.output import Snapshot, read_vtu

    parts = [read_vtu(p) for p in pieces_of(path)]
    if not parts:
        raise CaseError(f"{str(path)!r} names no pieces")
    points, cells, offset = [], {}, 0
    for s in parts:
        points.append(s.points)
        for ctype, conn in s.cells:
            cells.setdefault(ctype, []).append(conn + offset)
        offset += s.points.shape[0]
    def joined(key):
        return {k: np.concatenate([getattr(s, key)[k] for s in parts])
                for k in getattr(parts[0], key)}
    return Snapshot(np.concatenate(points), [(t, np.concatenate(c)) for t, c in cells.items()],
                    joined("cell_data"), joined("point_data"), parts[0].field_data)
