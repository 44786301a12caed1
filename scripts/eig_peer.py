#!/usr/bin/env python3
"""Times LAPACK's nonsymmetric eigensolver (SciPy's ``eigvals`` / ``eig``, i.e. ``dgeev``
through SciPy's OpenBLAS) on the A matrix of a model file, for comparison with faer's
eigendecomposition in ``examples/hinf_stages.rs`` (docs/performance.md).

    python3 scripts/make_big_model.py 1996 > /tmp/m1996.json
    OPENBLAS_NUM_THREADS=1 python3 scripts/eig_peer.py /tmp/m1996.json
    OPENBLAS_NUM_THREADS=2 python3 scripts/eig_peer.py /tmp/m1996.json

Prints two rounds of: eigenvalues only, eigenvalues and right vectors, Hessenberg form.
"""

import json
import sys
import time

import numpy as np
import scipy.linalg as sl


def main():
    if len(sys.argv) != 2:
        print(__doc__)
        return 2
    with open(sys.argv[1]) as f:
        a = np.array(json.load(f)["a"], dtype=float)
    print("n = %d" % a.shape[0])
    for _ in range(2):
        t = time.perf_counter()
        sl.eigvals(a)
        values = time.perf_counter() - t
        t = time.perf_counter()
        sl.eig(a)
        vectors = time.perf_counter() - t
        t = time.perf_counter()
        sl.hessenberg(a)
        hess = time.perf_counter() - t
        print("eigenvalues %.2f s, with vectors %.2f s, Hessenberg form %.2f s"
              % (values, vectors, hess))
    return 0


if __name__ == "__main__":
    sys.exit(main())
