"""Scale-out with MPI (docs/mpi.md): ``mpiexec -n K hybrid run CASE``.

    comm        the communicator a run reduces over (``SERIAL`` in a one-process run, which
                never imports mpi4py; ``world()`` under mpiexec)
    partition   cells by graph partition of the face graph (pymetis), weighted by faces
    fv          the finite volumes of one rank: its cells and two layers of halo cells
    output      one PVTU of per-rank pieces per snapshot, indexed by the run's PVD

Every rank builds the same case; the answer does not depend on the number of ranks (the
fields are bitwise those of the serial run: docs/mpi.md says why).
"""
