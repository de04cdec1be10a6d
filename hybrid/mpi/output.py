"""The output of an MPI run: every rank writes its piece of each snapshot
(``snapshots/NAME_00003.r00001.vtu``), rank 0 the PVTU index naming the pieces
(``snapshots/NAME_00003.pvtu``), the PVD collection of the PVTUs, ``history.csv`` and the
text files. Nothing is gathered on one rank.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from hybrid.io.output import RunWriter, _field_array, atomic_write_text
from hybrid.io.pvtu import pvtu_text


class PieceWriter(RunWriter):
    """``RunWriter`` of one rank of an MPI run (collective: every rank calls every method)."""

    def __init__(self, comm, out_dir, provenance, *, name=None, resume=None):
        self.comm = comm
        super().__init__(out_dir, provenance, name=name, resume=resume)
        comm.barrier()  # stale files are gone before any rank writes

    def _pieces(self):
        return re.compile(re.escape(self.name) + r"(?:_([A-Za-z0-9-]+))?_(\d{5,})"
                          r"(?:\.r\d{5,}\.vtu|\.pvtu)")

    def _remove_stale(self) -> None:
        if self.comm.root:
            super()._remove_stale()
            for p in self.snapshot_dir.iterdir():
                if self._pieces().fullmatch(p.name):
                    p.unlink()

    def _resume(self, resume) -> None:
        if not self.comm.root:
            self._entries = list(resume.entries)
            for e in self._entries:
                self._parts.setdefault(e.name, e.part)
            self._counts = dict(resume.counts)
            return
        super()._resume(resume)
        for p in self.snapshot_dir.iterdir():
            m = self._pieces().fullmatch(p.name)
            if m and int(m.group(2)) >= self._counts.get(m.group(1) or "", 0):
                p.unlink()

    def _write_pvd(self) -> None:
        if self.comm.root:
            super()._write_pvd()

    def write_vtu(self, path, t, step, points, cells=None, cell_data=None, point_data=None) -> Path:
        """This rank's piece ``STEM.rNNNNN.vtu`` of ``path`` and (rank 0) the PVTU ``STEM.pvtu``
        naming every rank's piece; returns the PVTU's path (what a snapshot lists)."""
        path = Path(path).with_suffix(".pvtu")
        piece = lambda q: f"{path.stem}.r{q:05d}.vtu"  # noqa: E731
        super().write_vtu(path.with_name(piece(self.comm.rank)), t, step, points, cells,
                          cell_data, point_data)
        self.comm.barrier()  # every piece is whole before the index names it
        if self.comm.root:
            pts = np.asarray(points)
            dim = 1 if pts.ndim == 1 else pts.shape[1]
            ncells = (pts.shape[0] if cells is None else sum(len(c) for _, c in cells))
            cdata = {k: _field_array(k, a, ncells, dim, "cell") for k, a in (cell_data or {}).items()}
            pdata = {k: _field_array(k, a, pts.shape[0], dim, "point")
                     for k, a in (point_data or {}).items()}
            atomic_write_text(path, pvtu_text([piece(q) for q in range(self.comm.size)],
                                              cdata, pdata))
        return path

    def history(self, step, t, dt, totals, names) -> None:
        if self.comm.root:
            super().history(step, t, dt, totals, names)

    def write_text(self, name, text) -> Path:
        path = self.out_dir / name
        if self.comm.root:
            super().write_text(name, text)
        return path
