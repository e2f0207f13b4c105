r"""The DAE's residual and Jacobian (rows in :mod:`tts_petsc.assembly`): one numba pass over the
local elements and the owned vertices that produces the whole local residual, and one that
produces the values of the whole local Jacobian in a fixed order.

``tests/test_compiled_assembly.py`` holds both to the independent numpy oracle (``tests/oracle``)
at round-off level on random states.  What a pass does:

1. the climber paths P, dP/dt, d^2P/dt^2 of every climber at t (:func:`~tts_petsc.physics.
   kernels.climbers.climber_paths_into`, Eq. 26 and the speed-jump impulse), looked up per vertex;
2. for each local element: its q, v, a gathered from the state arrays (positions relative to the
   element's first node's reference O_a, dw/dt from the path), the element pass
   (:func:`~tts_petsc.physics.kernels.element.element_terms`; an element without a moving material
   point, w = dw/dt = 0 at both nodes, through :func:`~tts_petsc.physics.kernels.lagrangian.
   lagrangian_terms`, the same to round-off and cheaper), and its rows scattered into the V
   and lambda rows of its two vertices (the V rows of a prescribed body left out);
3. for each owned vertex: the point mass's inertia and gravity in the V rows (m (du/dt +
   2 omega x u + omega x (omega x X) + grad phi(X)), gravity from
   :func:`~tts_petsc.physics.kernels.gravity.gravity_at`), dX/dt - V, the p, w and lambda rows
   (a prescribed body: X - X_pres(t), V - V_pres(t)).

The residual pass writes (after zeroing) the whole array it is given: the local (ghosted) vector
of the rank, or on one rank the global vector itself, whose layout is then the same.  The Jacobian
pass writes (after zeroing) a value buffer through per-mesh positions: the entries of every
element (8 rows x 16 columns) and of every owned vertex (:data:`NODE_ENTRIES`), the matrix's
pattern being exactly these entries (:func:`jacobian_csr`, registered with
:meth:`tts_petsc.mesh.TetherMesh.jacobian_layout`, the matrices made by
:meth:`CompiledAssembly.create_jacobian`: ~105 entries a node, where the DM's
pattern has 243).  The buffer is the matrix's own value arrays (a matrix of
:meth:`~tts_petsc.mesh.TetherMesh.create_matrix`: sequential AIJ, or MPI AIJ over split
diagonal/off-diagonal arrays), so no PETSc call sets values, except one ``setValuesIJV`` with
ADD_VALUES for the rows of ghost vertices (their owner adds them at assembly); for any other
matrix the whole buffer goes in one ``setValuesIJV`` call.  (Measured with petsc4py 3.18: one
``setValuesIJV`` of all entries costs ~45 ns an entry, 0.24 s a call at 1e5 elements on 2 ranks,
six times the pass itself; ``setValuesCSR`` takes owned rows only, and 3.18 has no COO assembly.)

Per-mesh arrays (built once by :class:`CompiledAssembly`; numba cannot take the Python objects):

* ``cells`` (nc, 2) int64: local vertex of each element's nodes a, b;
* ``cell_f`` (nc, 6): O_a and O_b - O_a of each element, m;
* ``vert_i`` (nv, 4) int64: offset of the vertex's 9 dofs in the state arrays, its climber (-1:
  none), its prescribed-body slot (-1: free), 1 if owned;
* ``vert_f`` (nv, 5): point mass (kg), reference position O (m), material coordinate at
  creation (m: P of a node without climber);
* ``params``: :func:`~tts_petsc.physics.kernels.element.element_params` (gravity, frame, tether);
* ``climbers`` (n, ROW) and ``jumps`` (m, 4): :func:`~tts_petsc.physics.profiles.climber_table`,
  :func:`~tts_petsc.physics.profiles.jump_table`;
* ``prescribed`` (n_fixed, 6): X_pres, V_pres of each prescribed body in rotating axes (per call).

A field that the frame's rotation turns (J2 on an inclined orbit: the Earth's pole moves in the
rotating axes) has its packed direction in ``params`` set in rotating axes at each call's t.
"""
from __future__ import annotations

import numpy as np

from .layout import DOFS_PER_NODE, LAMBDA_DOF, P_DOF, W_DOF
from .physics.kernels.climbers import climber_paths_into
from .physics.kernels.element import GRAVITY, ORIGIN, cross_matrix, element_terms
from .physics.kernels.gravity import gravity_at
from .physics.kernels.jit import jit as _jit
from .physics.kernels.lagrangian import is_lagrangian, lagrangian_terms
from .physics.profiles import climber_table, jump_table

#: The entries of a vertex's 9 x 9 block that the Jacobian pass writes: X-X and X-V diagonals
#: (dX/dt - V), the V-X and V-V blocks of the point mass, the p, w and lambda diagonals.
NODE_ENTRIES = np.zeros((DOFS_PER_NODE, DOFS_PER_NODE), dtype=bool)
for _i in range(3):
    NODE_ENTRIES[_i, _i] = NODE_ENTRIES[_i, 3 + _i] = True
NODE_ENTRIES[3:6, 0:6] = True
NODE_ENTRIES[P_DOF, P_DOF] = NODE_ENTRIES[W_DOF, W_DOF] = NODE_ENTRIES[LAMBDA_DOF, LAMBDA_DOF] = True
NODE_ENTRIES.flags.writeable = False

#: Columns of ``vert_i`` and ``vert_f``.
VI_DOF, VI_CLIMBER, VI_PRESCRIBED, VI_OWNED = range(4)
VF_MASS, VF_O, VF_MATERIAL = 0, 1, 4


@_jit
def _vertex_path(vert_i, vert_f, v, paths):
    """P, dP/dt, d^2P/dt^2 of local vertex v (a climber's path, or its fixed material point)."""
    c = vert_i[v, VI_CLIMBER]
    if c >= 0:
        return paths[c, 0], paths[c, 1], paths[c, 2]
    return vert_f[v, VF_MATERIAL], 0.0, 0.0


@_jit
def _element(k, cells, cell_f, vert_i, vert_f, paths, u, ud):
    """Element k's vertices va, vb, their dof offsets oa, ob, its q, v, a (8-tuples in the
    element's local order) from the state arrays, and its reference origin O_a."""
    va, vb = cells[k, 0], cells[k, 1]
    oa, ob = vert_i[va, VI_DOF], vert_i[vb, VI_DOF]
    path_acc_a = _vertex_path(vert_i, vert_f, va, paths)[2]
    path_acc_b = _vertex_path(vert_i, vert_f, vb, paths)[2]
    qk = (u[oa], u[oa + 1], u[oa + 2], u[ob] + cell_f[k, 3], u[ob + 1] + cell_f[k, 4], u[ob + 2] + cell_f[k, 5],
          u[oa + P_DOF], u[ob + P_DOF])
    vk = (u[oa + 3], u[oa + 4], u[oa + 5], u[ob + 3], u[ob + 4], u[ob + 5], u[oa + W_DOF], u[ob + W_DOF])
    ak = (ud[oa + 3], ud[oa + 4], ud[oa + 5], ud[ob + 3], ud[ob + 4], ud[ob + 5], path_acc_a, path_acc_b)
    return va, vb, oa, ob, qk, vk, ak, (cell_f[k, 0], cell_f[k, 1], cell_f[k, 2])


@_jit
def _check(u, ud, cells, cell_f, vert_i, vert_f, climbers, paths):
    """numba does not check bounds: refuse arrays that do not fit each other."""
    nc, nv = cells.shape[0], vert_i.shape[0]
    if (cells.shape[1] != 2 or cell_f.shape[0] != nc or cell_f.shape[1] != 6 or vert_i.shape[1] != 4
            or vert_f.shape[0] != nv or vert_f.shape[1] != 5 or u.shape[0] != ud.shape[0]):
        raise ValueError("compiled assembly: per-mesh arrays of mismatched shapes")
    for v in range(nv):
        if vert_i[v, VI_DOF] < 0 or vert_i[v, VI_DOF] + DOFS_PER_NODE > u.shape[0] \
                or vert_i[v, VI_CLIMBER] >= climbers.shape[0]:
            raise ValueError("compiled assembly: a vertex's dofs or climber out of range")
    for k in range(nc):
        if not (0 <= cells[k, 0] < nv and 0 <= cells[k, 1] < nv):
            raise ValueError("compiled assembly: an element's vertex out of range")
    if paths.shape[0] != climbers.shape[0]:
        raise ValueError("compiled assembly: paths and climbers differ in length")


@_jit
def residual_pass(u, ud, f, t, t0, h, cells, cell_f, vert_i, vert_f, params, climbers, jumps, prescribed):
    """The whole local residual F(t, U, dU/dt) into f (zeroed first; same layout as u).

    u, ud: state and its rate (local or, on one rank, global arrays); t: time (s); t0, h: start
    and length of the step being taken (s; h = 0: no impulse of speed jumps); the per-mesh arrays
    of the module docstring."""
    paths = np.empty((climbers.shape[0], 3))
    _check(u, ud, cells, cell_f, vert_i, vert_f, climbers, paths)
    if f.shape[0] != u.shape[0] or prescribed.shape[1] != 6:
        raise ValueError("residual pass: f must match u, prescribed must be (n, 6)")
    for v in range(vert_i.shape[0]):
        if vert_i[v, VI_PRESCRIBED] >= prescribed.shape[0]:
            raise ValueError("residual pass: a prescribed-body slot beyond the prescribed array")
    climber_paths_into(climbers, jumps, t, t0, h, paths)
    W = cross_matrix(params)
    fe = np.empty((1, 8))
    dummy = np.zeros((1, 8, 8))
    JI = np.empty((8, 12))
    H4 = np.empty((4, 4))
    f[:] = 0.0
    for k in range(cells.shape[0]):
        va, vb, oa, ob, qk, vk, ak, Oak = _element(k, cells, cell_f, vert_i, vert_f, paths, u, ud)
        if is_lagrangian(vk, ak):             # no moving material point: the plain element, ~20 % cheaper
            lagrangian_terms(qk, vk, ak, Oak, params, W, False, fe, dummy, dummy, dummy, 0, H4)
        else:
            element_terms(qk, vk, ak, Oak, params, W, False, fe, dummy, dummy, dummy, 0, JI, H4)
        if vert_i[va, VI_PRESCRIBED] < 0:
            for i in range(3):
                f[oa + 3 + i] += fe[0, i]
        if vert_i[vb, VI_PRESCRIBED] < 0:
            for i in range(3):
                f[ob + 3 + i] += fe[0, 3 + i]
        f[oa + LAMBDA_DOF] += fe[0, 6]
        f[ob + LAMBDA_DOF] += fe[0, 7]
    o0, o1, o2 = params[ORIGIN], params[ORIGIN + 1], params[ORIGIN + 2]
    for v in range(vert_i.shape[0]):
        if vert_i[v, VI_OWNED] == 0:
            continue
        o = vert_i[v, VI_DOF]
        # X = (X0 + O) + x (the residual and the Jacobian each keep the order they were checked in).
        X = ((o0 + vert_f[v, VF_O]) + u[o], (o1 + vert_f[v, VF_O + 1]) + u[o + 1],
             (o2 + vert_f[v, VF_O + 2]) + u[o + 2])
        V = (u[o + 3], u[o + 4], u[o + 5])
        slot = vert_i[v, VI_PRESCRIBED]
        if slot >= 0:
            for i in range(3):
                f[o + i] += X[i] - prescribed[slot, i]
                f[o + 3 + i] += V[i] - prescribed[slot, 3 + i]
        else:
            m = vert_f[v, VF_MASS]
            for i in range(3):
                f[o + i] += ud[o + i] - V[i]
            if m != 0.0:                      # a massless node (the tether's inner nodes): m (...) = 0
                _, g0, g1, g2, _, _ = gravity_at(params, GRAVITY, X[0], X[1], X[2], False)
                g = (g0, g1, g2)
                for i in range(3):
                    WV = W[i][0] * V[0] + W[i][1] * V[1] + W[i][2] * V[2]
                    W2X = 0.0
                    for j in range(3):
                        W2X += (W[i][0] * W[0][j] + W[i][1] * W[1][j] + W[i][2] * W[2][j]) * X[j]
                    f[o + 3 + i] += m * (ud[o + 3 + i] + 2.0 * WV + W2X + g[i])
        path_p, path_rate, _ = _vertex_path(vert_i, vert_f, v, paths)
        f[o + P_DOF] += u[o + P_DOF] - path_p
        f[o + W_DOF] += u[o + W_DOF] - path_rate
        f[o + LAMBDA_DOF] += -u[o + LAMBDA_DOF]


@_jit
def jacobian_pass(u, ud, vals, t, t0, h, shift, cells, cell_f, vert_i, vert_f, params, climbers, jumps,
                  cell_pos, node_pos):
    """The values of dF/dU + shift dF/d(dU/dt) into vals (zeroed first) at per-mesh positions.

    cell_pos (nc, 8, 16): position in vals of each element entry, rows (V_a, V_b, lambda_a,
    lambda_b), columns (X_a, X_b, p_a, p_b) then (V_a, V_b, w_a, w_b); -1 for an entry that is
    left out.  node_pos (nv, 9, 9): position of each :data:`NODE_ENTRIES` entry of an owned
    vertex's 9 x 9 block.  The positions are not checked here (numba does not check bounds
    either): :class:`CompiledAssembly` builds them once, within its value arrays."""
    paths = np.empty((climbers.shape[0], 3))
    _check(u, ud, cells, cell_f, vert_i, vert_f, climbers, paths)
    nc, nv = cells.shape[0], vert_i.shape[0]
    if (cell_pos.shape[0] != nc or cell_pos.shape[1] != 8 or cell_pos.shape[2] != 16
            or node_pos.shape[0] != nv or node_pos.shape[1] != 9 or node_pos.shape[2] != 9):
        raise ValueError("jacobian pass: cell_pos must be (nc, 8, 16) and node_pos (nv, 9, 9)")
    climber_paths_into(climbers, jumps, t, t0, h, paths)
    W = cross_matrix(params)
    fe = np.empty((1, 8))
    Jq = np.empty((1, 8, 8))
    Jv = np.empty((1, 8, 8))
    M = np.empty((1, 8, 8))
    JI = np.empty((8, 12))
    H4 = np.empty((4, 4))
    vals[:] = 0.0
    for k in range(nc):
        va, vb, oa, ob, qk, vk, ak, Oak = _element(k, cells, cell_f, vert_i, vert_f, paths, u, ud)
        element_terms(qk, vk, ak, Oak, params, W, True, fe, Jq, Jv, M, 0, JI, H4)
        fixed_a = vert_i[va, VI_PRESCRIBED] >= 0
        fixed_b = vert_i[vb, VI_PRESCRIBED] >= 0
        for r in range(8):
            if (r < 3 and fixed_a) or (3 <= r < 6 and fixed_b):
                continue                      # a prescribed body's V rows: V - V_pres(t)
            for c in range(8):
                p = cell_pos[k, r, c]
                if p >= 0:
                    vals[p] += Jq[0, r, c]
            for c in range(8):
                p = cell_pos[k, r, 8 + c]
                if p >= 0:
                    # dw/dt comes from the path, not from dU/dt: no shift M in the w columns.
                    vals[p] += Jv[0, r, c] + shift * M[0, r, c] if c < 6 else Jv[0, r, c]
    o0, o1, o2 = params[ORIGIN], params[ORIGIN + 1], params[ORIGIN + 2]
    for v in range(nv):
        if vert_i[v, VI_OWNED] == 0:
            continue
        o = vert_i[v, VI_DOF]
        if vert_i[v, VI_PRESCRIBED] >= 0:
            for i in range(3):
                vals[node_pos[v, i, i]] += 1.0
                vals[node_pos[v, 3 + i, 3 + i]] += 1.0
        else:
            m = vert_f[v, VF_MASS]
            # X = (x + O) + X0.
            X = ((u[o] + vert_f[v, VF_O]) + o0, (u[o + 1] + vert_f[v, VF_O + 1]) + o1,
                 (u[o + 2] + vert_f[v, VF_O + 2]) + o2)
            _, _, _, _, K, S = gravity_at(params, GRAVITY, X[0], X[1], X[2], True)
            # the Hessian K I - S, S's upper triangle 00 01 02 11 12 22
            hessian = ((K - S[0], -S[1], -S[2]), (-S[1], K - S[3], -S[4]), (-S[2], -S[4], K - S[5]))
            for i in range(3):
                vals[node_pos[v, i, i]] += shift
                vals[node_pos[v, i, 3 + i]] += -1.0
                for j in range(3):
                    W2 = W[i][0] * W[0][j] + W[i][1] * W[1][j] + W[i][2] * W[2][j]
                    vals[node_pos[v, 3 + i, j]] += m * (hessian[i][j] + W2)
                    dv = shift + 2.0 * W[i][j] if i == j else 2.0 * W[i][j]
                    vals[node_pos[v, 3 + i, 3 + j]] += m * dv
        vals[node_pos[v, P_DOF, P_DOF]] += 1.0
        vals[node_pos[v, W_DOF, W_DOF]] += 1.0
        vals[node_pos[v, LAMBDA_DOF, LAMBDA_DOF]] += -1.0


@_jit
def _entry(e, cell_rows, cell_cols, node_dofs, mask_r, mask_c):
    """(row, column) of entry e of :func:`jacobian_csr`'s list."""
    n_cell = cell_rows.shape[0] * 128
    if e < n_cell:
        k = e // 128
        return cell_rows[k, (e // 16) % 8], cell_cols[k, e % 16]
    e -= n_cell
    v, j = e // mask_r.shape[0], e % mask_r.shape[0]
    return node_dofs[v, mask_r[j]], node_dofs[v, mask_c[j]]


@_jit
def jacobian_csr(cell_rows, cell_cols, node_dofs, mask_r, mask_c, n_global):
    """The distinct entries the Jacobian pass writes as a CSR over the rows they touch.

    The entries: for each element k, rows cell_rows[k] (8) x columns cell_cols[k] (16), then for
    each owned vertex v the entries (node_dofs[v, mask_r[j]], node_dofs[v, mask_c[j]]) of its
    block (global indices in [0, n_global)).  Returns (row indices ascending, row pointers, sorted
    column indices, the position in the CSR's value array of every entry: (nc, 8, 16) and
    (n_vertices, len(mask_r)), int32).  Linear in the entries but for a sort within each row."""
    nc, nn, nm = cell_rows.shape[0], node_dofs.shape[0], mask_r.shape[0]
    n = nc * 128 + nn * nm
    local = np.full(n_global, -1, dtype=np.int64)
    for e in range(n):
        local[_entry(e, cell_rows, cell_cols, node_dofs, mask_r, mask_c)[0]] = 0
    n_rows = 0
    for r in range(n_global):
        if local[r] == 0:
            local[r] = n_rows
            n_rows += 1
    row_ids = np.empty(n_rows, dtype=np.int64)
    for r in range(n_global):
        if local[r] >= 0:
            row_ids[local[r]] = r
    start = np.zeros(n_rows + 1, dtype=np.int64)
    for e in range(n):
        start[local[_entry(e, cell_rows, cell_cols, node_dofs, mask_r, mask_c)[0]] + 1] += 1
    for l in range(n_rows):
        start[l + 1] += start[l]
    fill = start[:-1].copy()
    bucket = np.empty(n, dtype=np.int64)            # entries grouped by row
    for e in range(n):
        l = local[_entry(e, cell_rows, cell_cols, node_dofs, mask_r, mask_c)[0]]
        bucket[fill[l]] = e
        fill[l] += 1
    indptr = np.zeros(n_rows + 1, dtype=np.int64)
    indices = np.empty(n, dtype=np.int64)
    pos = np.empty(n, dtype=np.int32)
    longest = 0
    for l in range(n_rows):
        longest = max(longest, start[l + 1] - start[l])
    c = np.empty(longest, dtype=np.int64)            # a row's columns and entries, sorted
    ent = np.empty(longest, dtype=np.int64)
    nnz = 0
    for l in range(n_rows):
        a, b = start[l], start[l + 1]
        for j in range(b - a):                         # insertion sort: rows are short (~40)
            e = bucket[a + j]
            col = _entry(e, cell_rows, cell_cols, node_dofs, mask_r, mask_c)[1]
            i = j
            while i > 0 and c[i - 1] > col:
                c[i] = c[i - 1]
                ent[i] = ent[i - 1]
                i -= 1
            c[i] = col
            ent[i] = e
        last = -1
        for j in range(b - a):
            if c[j] != last:
                last = c[j]
                indices[nnz] = last
                nnz += 1
            pos[ent[j]] = nnz - 1
        indptr[l + 1] = nnz
    return (row_ids, indptr, indices[:nnz].copy(), pos[:nc * 128].copy().reshape(nc, 8, 16),
            pos[nc * 128:].copy().reshape(nn, nm))


# -- the PETSc side: per-mesh arrays and the two callbacks ----------------------------------------
class CompiledAssembly:
    """The residual and Jacobian callbacks of a :class:`~tts_petsc.assembly.TetherProblem` on its
    mesh (that class holds the per-mesh index maps and reference positions), through
    :func:`residual_pass` and :func:`jacobian_pass` (module docstring).

    Built once per mesh (a remesh builds a new problem); per call, the Python work is getting
    the arrays of the vectors, the prescribed bodies' positions (scenes with a ``fixed`` body)
    and one numba call; in parallel also the ghost exchange and, for the Jacobian, the ghost
    rows' ``setValuesIJV``."""

    def __init__(self, problem):
        from petsc4py import PETSc
        self._PETSc = PETSc
        self.problem = problem
        m = self.mesh = problem.mesh
        nv = len(m.vertex_node)
        # One rank: local and global vectors have the same layout, so the passes read U, dU/dt and
        # write F directly (no scatters).
        self.serial = (m.comm.size == 1 and np.array_equal(m.vertex_local_dofs, m.vertex_global_dofs)
                       and m.create_local_vector().getSize() == m.create_global_vector().getSize())
        self.fixed_nodes = sorted(n for n in problem.prescribed if n in set(m.vertex_node.tolist()))
        slot = np.full(nv, -1, dtype=np.int64)
        for s, node in enumerate(self.fixed_nodes):
            slot[m.vertex_node == node] = s
        self.vert_i = np.ascontiguousarray(np.column_stack([
            m.vertex_local_dofs[:, 0], m.nodes.climber[m.vertex_node], slot, m.owned]).astype(np.int64))
        self.vert_f = np.ascontiguousarray(np.column_stack([
            problem.node_mass[m.vertex_node], problem.node_reference[m.vertex_node],
            m.nodes.material[m.vertex_node]]).astype(float))
        self.cells = np.ascontiguousarray(m.cell_vertices, dtype=np.int64).reshape(-1, 2)
        self.cell_f = np.ascontiguousarray(np.column_stack([problem._cell_Oa, problem._cell_dO])).reshape(-1, 6)
        self.params = problem._params
        field = problem.field
        #: a field the frame's rotation turns (J2, inclined orbit): its direction is set in rotating
        #: axes at every call (:meth:`_gravity_at`); None: the packed field holds for every t
        self._turning_field = None if field.model.rotating_pole(field.params) is None else field
        self.climbers = climber_table(problem.climbers)
        self.jumps = jump_table(problem.climbers)
        self.prescribed = np.zeros((len(self.fixed_nodes), 6))
        self._jacobian_layout(problem)
        if not self.serial:
            self._local = m.create_local_vector()
            self._local_dot = m.create_local_vector()
            self._local_f = m.create_local_vector()

    def _jacobian_layout(self, problem):
        """Global rows and columns of every entry the Jacobian pass writes (elements: (nc, 8, 16);
        owned vertices: the :data:`NODE_ENTRIES` of their 9 x 9 blocks), registered with the mesh
        (:attr:`layout`: the matrices of :meth:`create_jacobian` get exactly these entries), and
        their positions in the value array."""
        PETSc = self._PETSc
        m = self.mesh
        nc, nv = len(self.cells), len(self.vert_i)
        owned = self.vert_i[:, VI_OWNED] != 0
        cell_rows = np.ascontiguousarray(problem.e_rows_global, dtype=np.int64)
        cell_cols = np.ascontiguousarray(np.concatenate([problem.e_q_global, problem.e_v_global], axis=1),
                                         dtype=np.int64).reshape(nc, 16)
        node_dofs = np.ascontiguousarray(problem.v_global, dtype=np.int64).reshape(-1, 9)   # owned
        mask_r, mask_c = (x.astype(np.int64) for x in np.nonzero(NODE_ENTRIES))
        n_global = m.create_global_vector().getSize()
        for a in (cell_rows, cell_cols, node_dofs):
            if a.size and (a.min() < 0 or a.max() >= n_global):
                raise ValueError("compiled assembly: a matrix entry outside the global matrix")
        row_ids, indptr, indices, self.cell_pos, own_pos = jacobian_csr(cell_rows, cell_cols, node_dofs, mask_r,
                                                                         mask_c, n_global)
        if len(indices) >= 2 ** 31:
            raise ValueError("compiled assembly: more than 2^31 matrix entries on one rank")
        layout, position = m.jacobian_layout(row_ids, indptr, indices)
        self.layout = layout
        if layout.size >= 2 ** 31:
            raise ValueError("compiled assembly: more than 2^31 matrix entries on one rank")
        # Positions in the matrices' value buffer ([diag | off | ghost], mesh.MatrixLayout).
        position = position.astype(np.int32)
        self.cell_pos = position[self.cell_pos]
        node_pos = np.full((nv, 9, 9), -1, dtype=np.int32)
        block = np.full((len(node_dofs), 9, 9), -1, dtype=np.int32)
        block[:, mask_r, mask_c] = position[own_pos]
        node_pos[owned] = block
        self.node_pos = node_pos
        for a in (self.cell_pos, self.node_pos):      # checked here once: the passes trust them
            a.flags.writeable = False
        self._values = None                           # for a matrix of another layout (setValuesIJV)
        self.ghost_values = slice(layout.n_diag + layout.n_off, layout.size)

    def create_jacobian(self):
        """A matrix of exactly the entries the Jacobian pass writes, over value arrays the pass
        writes in place (:meth:`tts_petsc.mesh.TetherMesh.create_matrix` with :attr:`layout`)."""
        return self.mesh.create_matrix(self.layout)

    # -- callbacks ------------------------------------------------------------------------------
    def _arrays(self, U, Udot):
        if self.serial:
            return U.getArray(readonly=True), Udot.getArray(readonly=True)
        dm = self.mesh.dm
        dm.globalToLocal(U, self._local)
        dm.globalToLocal(Udot, self._local_dot)
        return self._local.getArray(readonly=True), self._local_dot.getArray(readonly=True)

    def _prescribed_values(self, t):
        for s, node in enumerate(self.fixed_nodes):
            X, V = self.problem._prescribed_rotating(node, t)
            self.prescribed[s, :3], self.prescribed[s, 3:] = X, V
        return self.prescribed

    def _gravity_at(self, t):
        """The packed field in the frame's axes at t (a field the frame's rotation turns)."""
        field = self._turning_field
        field.model.in_rotating_axes(field.params, self.problem.frame.rotation(t),
                                     self.params[GRAVITY:GRAVITY + len(field.params)])

    def ifunction(self, ts, t, U, Udot, F):
        if self._turning_field is not None:
            self._gravity_at(t)
        t0, h = self.problem.step_of(ts)
        u, ud = self._arrays(U, Udot)
        f = F.getArray() if self.serial else self._local_f.getArray()
        residual_pass(u, ud, f, t, t0, h, self.cells, self.cell_f, self.vert_i, self.vert_f, self.params,
                      self.climbers, self.jumps, self._prescribed_values(t) if self.fixed_nodes else self.prescribed)
        if not self.serial:
            F.zeroEntries()
            self.mesh.dm.localToGlobal(self._local_f, F, addv=self._PETSc.InsertMode.ADD_VALUES)

    def ijacobian(self, ts, t, U, Udot, shift, J, P):
        if self._turning_field is not None:
            self._gravity_at(t)
        t0, h = self.problem.step_of(ts)
        u, ud = self._arrays(U, Udot)
        values = self.mesh.matrix_values(P)
        own = values is not None                    # our matrix: its own value arrays
        if own and len(values) != self.layout.size:
            raise RuntimeError("compiled assembly: the matrix's pattern is not this assembly's")
        if not own and self._values is None:
            self._values = np.zeros(self.layout.size)
        jacobian_pass(u, ud, values if own else self._values, t, t0, h, shift, self.cells, self.cell_f, self.vert_i,
                      self.vert_f, self.params, self.climbers, self.jumps, self.cell_pos, self.node_pos)
        add = self._PETSc.InsertMode.ADD_VALUES
        if own:
            rows, indptr, indices = self.layout.ghost
            if len(rows):                            # rows other ranks own: added at assembly
                P.setValuesIJV(indptr, indices, values[self.ghost_values], addv=add, rowmap=rows)
        else:
            rows, indptr, indices = self.layout.ijv()
            P.zeroEntries()
            P.setValuesIJV(indptr, indices, self._values, addv=add, rowmap=rows)
        P.assemble()
        if J != P:
            J.assemble()
        return True
