"""The scheme of one MPI rank, by the case's ``scheme.name``."""
from __future__ import annotations

from hybrid.errors import CaseError


def distributed_scheme(case: dict, law, comm):
    """The scheme that runs the case's share on this rank (``comm.size`` > 1)."""
    name = case["scheme"]["name"]
    if name == "fv":
        from hybrid.mpi.fv import DistributedFV

        return DistributedFV.from_case(case, law, comm)
    if name == "sph-ale":
        from hybrid.mpi.sph_ale import DistributedSPHALE

        return DistributedSPHALE.from_case(case, law, comm)
    if name == "hybrid":
        from hybrid.mpi.hybrid import DistributedHybrid

        return DistributedHybrid.from_case(case, law, comm)
    raise CaseError(f"scheme.name = '{name}' does not run on several MPI ranks yet ('fv', "
                    f"'sph-ale' and 'hybrid' do); run it without mpiexec")
