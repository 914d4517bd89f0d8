"""The dense QP of the SQP (:mod:`.sqp`): Goldfarb-Idnani's dual active-set method, and the
positive-definite modification of the cost Hessian. Small, fixed sizes: scalar loops (numba).
"""

from __future__ import annotations

import math

import numpy as np

from ..._jit import jit
from ...geometry import FloatArray
from ._data import IntArray

__all__: list[str] = []


@jit
def _chol(A: FloatArray, n: int, L: FloatArray) -> bool:
    """Cholesky factor of the leading n x n block of A into L (lower); False if not PD."""
    for i in range(n):
        for j in range(i + 1):
            acc = A[i, j]
            for p in range(j):
                acc -= L[i, p] * L[j, p]
            if i == j:
                if acc <= 0.0:
                    return False
                L[i, i] = math.sqrt(acc)
            else:
                L[i, j] = acc / L[j, j]
    return True


@jit
def _chol_solve(L: FloatArray, n: int, rhs: FloatArray, out: FloatArray) -> None:
    """Solve ``L L^T out = rhs`` (leading n entries)."""
    for i in range(n):
        acc = rhs[i]
        for p in range(i):
            acc -= L[i, p] * out[p]
        out[i] = acc / L[i, i]
    for i in range(n - 1, -1, -1):
        acc = out[i]
        for p in range(i + 1, n):
            acc -= L[p, i] * out[p]
        out[i] = acc / L[i, i]


@jit
def _dot(a: FloatArray, b: FloatArray, n: int) -> float:
    acc = 0.0
    for p in range(n):
        acc += a[p] * b[p]
    return acc


@jit
def _qp_solve(
    H: FloatArray, g: FloatArray, C: FloatArray, b: FloatArray, rows: IntArray, nr: int,
    n: int, n_init: int, x: FloatArray, u: FloatArray,
) -> tuple[int, int]:  # fmt: skip
    """Goldfarb-Idnani dual active-set method: ``min 1/2 x'Hx + g'x  s.t.  C_j x <= b_j``.

    Over the first n variables (H[:n, :n] positive definite) and the rows ``rows[:nr]`` of
    C; the first n_init of them (independent) start active when their multipliers come out
    positive. Then the most violated row (normalised by its norm) is added one at a time,
    dropping active rows whose multiplier would turn negative; ``H^-1 C_j^T`` is computed
    only for rows that are used. Returns (status, iterations): 0 solved, -1 infeasible,
    -2 iteration limit, -3 H not positive definite. u[j] receives row j's multiplier.
    """
    L, LM, M = np.empty((n, n)), np.empty((n, n)), np.empty((n, n))
    if not _chol(H, n, L):
        return -3, 0
    m = C.shape[0]
    HiC, have, nrm = np.empty((m, n)), np.zeros(m, dtype=np.bool_), np.empty(m)
    act = np.zeros(m, dtype=np.bool_)
    for tr in range(nr):
        j = rows[tr]
        nrm[j] = max(math.sqrt(_dot(C[j], C[j], n)), 1e-300)
        u[j] = 0.0
    _chol_solve(L, n, g, x)
    for p in range(n):
        x[p] = -x[p]
    A, uA = np.empty(n, dtype=np.int64), np.empty(n)
    rhs, r, dz = np.empty(n), np.empty(n), np.empty(n)
    q = min(n_init, n)
    for a in range(q):
        A[a] = rows[a]
        _chol_solve(L, n, C[A[a]], HiC[A[a]])
        have[A[a]] = True
    for a in range(q):  # multipliers of the starting set: M u = C_A x0 - b_A
        rhs[a] = _dot(C[A[a]], x, n) - b[A[a]]
        for c in range(q):
            M[a, c] = _dot(C[A[a]], HiC[A[c]], n)
    ok = q > 0 and _chol(M, q, LM)
    if ok:
        _chol_solve(LM, q, rhs, uA)
        for a in range(q):
            ok = ok and uA[a] > 0.0
    if ok:
        for a in range(q):
            act[A[a]] = True
            for p in range(n):
                x[p] -= uA[a] * HiC[A[a], p]
    else:
        q = 0
    it = 0
    while it < 4 * nr + 20:
        best, worst = -1, 1e-10
        for tr in range(nr):
            j = rows[tr]
            if not act[j]:
                v = (_dot(C[j], x, n) - b[j]) / nrm[j]
                if v > worst:
                    best, worst = j, v
        if best < 0:
            for a in range(q):
                u[A[a]] = uA[a]
            return 0, it
        if not have[best]:
            _chol_solve(L, n, C[best], HiC[best])
            have[best] = True
        up = 0.0
        while True:
            it += 1
            for a in range(q):  # r = (C_A H^-1 C_A^T)^-1 C_A H^-1 C_p^T
                rhs[a] = _dot(C[A[a]], HiC[best], n)
                for c in range(a, q):
                    M[a, c] = M[c, a] = _dot(C[A[a]], HiC[A[c]], n)
            if q > 0 and not _chol(M, q, LM):
                return -1, it
            if q > 0:
                _chol_solve(LM, q, rhs, r)
            for p in range(n):  # primal direction dz = -H^-1 (C_p^T - C_A^T r)
                dz[p] = -HiC[best, p]
                for a in range(q):
                    dz[p] += r[a] * HiC[A[a], p]
            kappa, viol = -_dot(C[best], dz, n), _dot(C[best], x, n) - b[best]
            full = _dot(C[best], HiC[best], n)
            t_full = viol / kappa if (kappa > 1e-11 * full and q < n) else np.inf
            t_part, drop = np.inf, -1
            for a in range(q):
                if r[a] > 1e-14 and uA[a] / r[a] < t_part:
                    t_part, drop = uA[a] / r[a], a
            if t_full == np.inf and t_part == np.inf:
                return -1, it
            t = min(t_full, t_part)
            if t_full < np.inf:
                for p in range(n):
                    x[p] += t * dz[p]
            for a in range(q):
                uA[a] -= t * r[a]
            up += t
            if t_full <= t_part:
                A[q], uA[q], act[best] = best, up, True
                q += 1
                break
            act[A[drop]] = False
            for a in range(drop, q - 1):
                A[a], uA[a] = A[a + 1], uA[a + 1]
            q -= 1
    return -2, it


@jit
def _qp_two_phase(
    H: FloatArray, g: FloatArray, C: FloatArray, b: FloatArray, nc: int, k: int, m: int,
    x: FloatArray, u: FloatArray, rows: IntArray,
) -> tuple[int, int]:  # fmt: skip
    """The QP of the module notes, first without slacks (the plan's 2k variables, collision
    and hard rows), and only if that is infeasible with the slacks (3k + 1 variables, all
    rows, starting from the slack bounds). Returns (status, iterations)."""
    n, N = 2 * k, 3 * k + 1
    nr = 0
    for j in range(m):
        if j < nc or j >= nc + k + 1:
            rows[nr] = j
            nr += 1
    status, it = _qp_solve(H, g, C, b, rows, nr, n, nr - nr, x, u)
    if status == 0:
        for p in range(n, N):
            x[p] = 0.0
        for j in range(nc, nc + k + 1):
            u[j] = 0.0
        return status, it
    for j in range(k + 1):
        rows[j] = nc + j
    nr = k + 1
    for j in range(m):
        if j < nc or j >= nc + k + 1:
            rows[nr] = j
            nr += 1
    status, it2 = _qp_solve(H, g, C, b, rows, nr, N, k + 1, x, u)
    return status, it + it2


@jit
def _basis(Y: FloatArray, n_act: int, n: int, V: FloatArray) -> int:
    """Orthonormal basis V (n, n) whose first q columns span the rows Y[:n_act]; returns q."""
    v = np.empty(n)
    q, n_span = 0, -1
    for cand in range(n_act + n):
        if cand == n_act:
            n_span = q
        if q == n:
            break
        for p in range(n):
            v[p] = Y[cand, p] if cand < n_act else (1.0 if p == cand - n_act else 0.0)
        n0 = math.sqrt(_dot(v, v, n))
        for _rep in range(2):  # Gram-Schmidt, twice
            for c in range(q):
                proj = 0.0
                for p in range(n):
                    proj += V[p, c] * v[p]
                for p in range(n):
                    v[p] -= proj * V[p, c]
        nv = math.sqrt(_dot(v, v, n))
        if nv > (1e-8 if cand < n_act else 1e-6) * max(n0, 1e-300):
            for p in range(n):
                V[p, q] = v[p] / nv
            q += 1
    return q if n_span < 0 else n_span


@jit
def _clip_block(A: FloatArray, lo: int, hi: int, floor: float) -> None:
    """Raise the eigenvalues of the symmetric block ``A[lo:hi, lo:hi]`` to >= floor, in place.

    Cyclic Jacobi rotations diagonalise the block (a few sweeps at these sizes); only the
    eigenvalues below the floor change.
    """
    nb = hi - lo
    B, V = np.empty((nb, nb)), np.empty((nb, nb))
    for i in range(nb):
        for j in range(nb):
            B[i, j] = A[lo + i, lo + j]
            V[i, j] = 1.0 if i == j else 0.0
    for _sweep in range(30):
        off, diag = 0.0, 0.0
        for i in range(nb):
            diag += B[i, i] * B[i, i]
            for j in range(i + 1, nb):
                off += B[i, j] * B[i, j]
        if off <= 1e-24 * diag + 1e-300:
            break
        for p in range(nb - 1):
            for q in range(p + 1, nb):
                bpq = B[p, q]
                if abs(bpq) <= 1e-300:
                    continue
                th = (B[q, q] - B[p, p]) / (2.0 * bpq)
                t = (1.0 if th >= 0.0 else -1.0) / (abs(th) + math.sqrt(th * th + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                sn = t * c
                for e in range(nb):
                    bp, bq = B[e, p], B[e, q]
                    B[e, p], B[e, q] = c * bp - sn * bq, sn * bp + c * bq
                for e in range(nb):
                    bp, bq = B[p, e], B[q, e]
                    B[p, e], B[q, e] = c * bp - sn * bq, sn * bp + c * bq
                for e in range(nb):
                    vp, vq = V[e, p], V[e, q]
                    V[e, p], V[e, q] = c * vp - sn * vq, sn * vp + c * vq
    for i in range(nb):
        for j in range(nb):
            acc = 0.0
            for e in range(nb):
                acc += V[i, e] * max(abs(B[e, e]), floor) * V[j, e]
            A[lo + i, lo + j] = acc


@jit
def _qp_hessian(
    He: FloatArray, Hc: FloatArray, Y: FloatArray, n_act: int, floor: float, H: FloatArray
) -> None:
    """QP Hessian from the exact cost Hessian He (see the module notes).

    He itself if ``He >= floor I``; else, with no active constraint, Hc (the sum of the
    per-step blocks with their eigenvalues raised to the floor); else, in an orthonormal
    basis split by the active normals Y[:n_act], He on their null space with its
    eigenvalues raised to the floor, Hc on their span, and no cross terms.
    """
    n = He.shape[0]
    V, T, Hv = np.empty((n, n)), np.empty((n, n)), np.empty((n, n))
    for p in range(n):  # fast path: He - floor I positive definite, keep He as it is
        for c in range(n):
            T[p, c] = He[p, c] - (floor if p == c else 0.0)
    definite = _chol(T, n, V)
    if definite or n_act == 0:
        src = He if definite else Hc
        for p in range(n):
            for c in range(n):
                H[p, c] = src[p, c]
        return
    q = _basis(Y, n_act, n, V)
    for a in range(n):  # Hv = V^T (He | Hc) V without the cross blocks
        for c in range(n):
            acc = 0.0
            if (a < q) == (c < q):
                S = Hc if a < q else He
                for p in range(n):
                    for e in range(n):
                        acc += V[p, a] * S[p, e] * V[e, c]
            Hv[a, c] = acc
    _clip_block(Hv, q, n, floor)
    for p in range(n):  # H = V Hv V^T
        for c in range(n):
            acc = 0.0
            for a in range(n):
                acc += V[p, a] * Hv[a, c]
            T[p, c] = acc
    for p in range(n):
        for e in range(n):
            acc = 0.0
            for c in range(n):
                acc += T[p, c] * V[e, c]
            H[p, e] = acc
