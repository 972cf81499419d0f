#!/usr/bin/env python3
"""Peer for `host-tools bench laplace --peer pyamg|spsolve`: solves the same floor problem.

Reads DIR/fixed.npy (uint8, 1 = Dirichlet cell) and DIR/values.npy (float64: Dirichlet values
and the initial guess), assembles the same 5-point system on the free cells, and solves it with
PyAMG's Ruge-Stuben solver (setup + solve timed) or SciPy's spsolve, to the relative residual
given. Prints one JSON object.
"""
import json
import sys
import time

import numpy as np
import scipy.sparse as sp


def assemble(fixed, values):
    ny, nx = fixed.shape
    free = ~fixed
    idx = -np.ones(fixed.shape, dtype=np.int64)
    n = int(free.sum())
    idx[free] = np.arange(n)
    rows, cols, data = [idx[free]], [idx[free]], [np.full(n, 4.0)]
    b = np.zeros(n)
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        nb_idx = np.roll(np.roll(idx, -dy, axis=0), -dx, axis=1)
        nb_fixed = np.roll(np.roll(fixed, -dy, axis=0), -dx, axis=1)
        nb_val = np.roll(np.roll(values, -dy, axis=0), -dx, axis=1)
        m = free & ~nb_fixed
        rows.append(idx[m])
        cols.append(nb_idx[m])
        data.append(np.full(int(m.sum()), -1.0))
        mf = free & nb_fixed
        np.add.at(b, idx[mf], nb_val[mf])
    a = sp.csr_matrix((np.concatenate(data), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    return a, b, idx, free


def main():
    d, peer, tol = sys.argv[1], sys.argv[2], float(sys.argv[3])
    fixed = np.load(f"{d}/fixed.npy").astype(bool)
    values = np.load(f"{d}/values.npy")
    a, b, idx, free = assemble(fixed, values)
    x0 = values[free]
    t0 = time.perf_counter()
    if peer == "pyamg":
        import pyamg

        ml = pyamg.ruge_stuben_solver(a)
        x = ml.solve(b, x0=x0, tol=tol, maxiter=500, accel="cg")
    elif peer == "spsolve":
        import scipy.sparse.linalg as spl

        x = spl.spsolve(a.tocsc(), b)
    else:
        raise SystemExit(f"unknown peer {peer!r}, expected pyamg or spsolve")
    seconds = time.perf_counter() - t0
    res = float(np.linalg.norm(b - a @ x) / np.linalg.norm(b))
    print(json.dumps({"peer": peer, "seconds": seconds, "rel_residual": res, "unknowns": int(a.shape[0])}))


if __name__ == "__main__":
    main()
