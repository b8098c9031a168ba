"""The transform of scanner clouds into the world frame, on the serialised bytes.

:class:`CloudTransformer`: the transform of one input layout into the output layout,
float64 x y z (``precision``), the input's other fields passed through, optional
``sigma_x/y/z`` or ``cov_xx..cov_zz`` fields; it works in cache-sized blocks on strided
views of the input buffer and writes into the output buffer (no per-point Python), or in
the compiled one-pass loop of :mod:`lsmetro_ros.core._affine_jit`.
:func:`point_cov_coefficients`: the per-point covariance as a quadratic in the rotated point.
"""
from __future__ import annotations

import numpy as np

from lsmetro_ros.core import _affine_jit
from lsmetro_ros.core.cdr import DATATYPE_SIZE, NP_FORMAT, FieldInfo
from lsmetro_ros.core.se3 import skew
from lsmetro_ros.errors import InputError

_CODE = {'f4': 7, 'f8': 8}

# --- per-point covariance as a quadratic in the rotated point -----------------------------

_MONOMIALS = 10  # 1, qx, qy, qz, qx^2, qy^2, qz^2, qx qy, qx qz, qy qz
_COV_ENTRIES = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def point_cov_coefficients(cov_world_scanner, R_world_scanner,
                           cov_points_scanner=None) -> np.ndarray:
    """(6, 10) coefficients ``W``: the covariance entries xx xy xz yy yz zz (m^2) of a point
    ``p_world = R p_scanner + t`` are ``W @ m(q)``, with ``q = R p_scanner`` (m, world axes)
    and ``m(q) = [1, qx, qy, qz, qx^2, qy^2, qz^2, qx qy, qx qz, qy qz]``.

    Exactly the first-order propagation of :func:`lsmetro_ros.core.se3.point_covariance_from_pose`
    (pose covariance 6x6, parent-frame perturbation) plus ``R C R^T`` for the scanner's
    own noise ``cov_points_scanner`` (3x3, m^2, scanner axes), written as a polynomial so
    that a block of points is one small matrix product.
    """
    S = np.asarray(cov_world_scanner, dtype=np.float64)
    if S.shape != (6, 6):
        raise InputError('cov_world_scanner', 'a 6x6 covariance', f'shape {S.shape}')
    R = np.asarray(R_world_scanner, dtype=np.float64)
    A, B, C = S[:3, :3], S[:3, 3:], S[3:, 3:]
    E = [skew(e) for e in np.eye(3)]          # [q]x = sum_a q_a E_a
    const = A.copy()
    if cov_points_scanner is not None:
        Cp = np.asarray(cov_points_scanner, dtype=np.float64)
        const = const + R @ Cp @ R.T
    # cov(q) = A - B S^T - S B^T + S C S^T with S = [q]x
    lin = [-(B @ E[a].T) - (E[a] @ B.T) for a in range(3)]
    quad = {(a, b): E[a] @ C @ E[b].T for a in range(3) for b in range(3)}
    W = np.zeros((6, _MONOMIALS))
    for k, (i, j) in enumerate(_COV_ENTRIES):
        W[k, 0] = const[i, j]
        for a in range(3):
            W[k, 1 + a] = lin[a][i, j]
            W[k, 4 + a] = quad[(a, a)][i, j]
        W[k, 7] = quad[(0, 1)][i, j] + quad[(1, 0)][i, j]
        W[k, 8] = quad[(0, 2)][i, j] + quad[(2, 0)][i, j]
        W[k, 9] = quad[(1, 2)][i, j] + quad[(2, 1)][i, j]
    return W


# --- the transform ---------------------------------------------------------------------------

_COV_NAMES = ('cov_xx', 'cov_xy', 'cov_xz', 'cov_yy', 'cov_yz', 'cov_zz')
_SIGMA_NAMES = ('sigma_x', 'sigma_y', 'sigma_z')
_UNCERTAINTY = ('none', 'sigma', 'covariance')


def _widest(*values: int) -> int:
    for w in (8, 4, 2, 1):
        if all(v % w == 0 for v in values):
            return w
    return 1


class CloudTransformer:
    """The transform of clouds of one input layout into the world-frame output layout.

    Output layout: ``x y z`` of ``precision`` (``'f8'`` default or ``'f4'``) at offsets 0,
    s, 2s; then the uncertainty fields (``uncertainty='sigma'``: ``sigma_x sigma_y
    sigma_z`` float32, m, standard deviations along the world axes;
    ``'covariance'``: ``cov_xx cov_xy cov_xz cov_yy cov_yz cov_zz`` float32, m^2); then
    every other input field, unchanged, each aligned to its element size; point_step padded
    to a multiple of 4 (the CDR data itself starts 4 mod 8, so 8 would align nothing).

    ``input_fields`` are :class:`FieldInfo` (or anything with name, offset, datatype,
    count) of an input that passed :func:`check_cloud`.
    """

    def __init__(self, input_fields, input_point_step: int, *, precision: str = 'f8',
                 uncertainty: str = 'none', block: int = 16384):
        if precision not in _CODE:
            raise InputError('precision', "'f8' or 'f4'", repr(precision))
        if uncertainty not in _UNCERTAINTY:
            raise InputError('uncertainty', f'one of {_UNCERTAINTY}', repr(uncertainty))
        self.precision, self.uncertainty = precision, uncertainty
        self.block = int(block)
        self.in_step = int(input_point_step)
        fin = {f.name: f for f in input_fields}
        self.in_xyz = [(fin[c].offset, NP_FORMAT[fin[c].datatype]) for c in 'xyz']
        s = np.dtype(precision).itemsize
        out = [FieldInfo(c, k * s, _CODE[precision]) for k, c in enumerate('xyz')]
        pos = 3 * s
        unames = {'none': (), 'sigma': _SIGMA_NAMES, 'covariance': _COV_NAMES}[uncertainty]
        self.unc_offset = pos
        for name in unames:
            out.append(FieldInfo(name, pos, 7))
            pos += 4
        segments = []   # (in_offset, out_offset, nbytes) of passed-through fields
        for f in sorted(input_fields, key=lambda f: f.offset):
            if f.name in ('x', 'y', 'z') or f.name in unames:
                continue
            size = DATATYPE_SIZE[f.datatype]
            pos += (-pos) % size
            out.append(FieldInfo(f.name, pos, f.datatype, f.count))
            segments.append([f.offset, pos, size * max(f.count, 1)])
            pos += size * max(f.count, 1)
        self.out_step = pos + (-pos) % 4
        self.out_fields = out
        merged = []
        for seg in segments:      # merge fields adjacent in both layouts into one copy
            if merged and merged[-1][0] + merged[-1][2] == seg[0] and \
                    merged[-1][1] + merged[-1][2] == seg[1]:
                merged[-1][2] += seg[2]
            else:
                merged.append(list(seg))
        self.copies = []
        for i_off, o_off, nb in merged:
            w = _widest(i_off, o_off, nb, self.in_step, self.out_step)
            self.copies.append((i_off // w, o_off // w, nb // w, np.dtype(f'<u{w}')))
        self._scratch = None
        #: the compiled one-pass loop (core/_affine_jit.py) for float32/float64 x y z
        #: without uncertainty fields; the numpy block loop otherwise
        self.use_jit = all(np.dtype('<' + d) in _affine_jit.JIT_INPUT_TYPES
                           for _, d in self.in_xyz)

    # The steps below run once per block of ``block`` points, on strided views: the input
    # block is read once (stays in cache for the pass-through copies), the output written
    # once. numpy does the arithmetic (3x4 affine as one matrix product).

    def _views(self, data_in, data_out, n):
        inp = np.frombuffer(data_in, dtype=np.uint8, count=n * self.in_step) \
            if not isinstance(data_in, np.ndarray) else data_in.reshape(-1)[:n * self.in_step]
        if not isinstance(data_out, np.ndarray):
            data_out = np.frombuffer(data_out, dtype=np.uint8)
        out = data_out.reshape(-1)[:n * self.out_step]
        if out.size != n * self.out_step or inp.size != n * self.in_step:
            raise InputError('data', f'{n} points', f'{inp.size} / {out.size} bytes')
        return inp, out

    @staticmethod
    def _field_view(buf, n, step, offset, dtype):
        """(n,) strided view of one scalar field; buf is a uint8 array of n * step bytes."""
        dt = np.dtype(dtype)
        return np.ndarray((n,), dtype=dt, buffer=buf, offset=offset, strides=(step,))

    def transform(self, data_in, data_out, n_points: int, T_world_scanner, *,
                  cov_world_scanner=None, cov_points_scanner=None) -> bool:
        """Write the world-frame cloud of ``n_points`` input points into ``data_out``.

        ``data_in``: bytes-like of ``n_points * input_point_step`` bytes (the input cloud's
        data); ``data_out``: writable bytes-like of ``n_points * out_step`` bytes.
        ``T_world_scanner``: 4x4 (m). ``cov_world_scanner`` (6x6) and
        ``cov_points_scanner`` (3x3, m^2, scanner axes) feed the uncertainty fields (zero
        if not given). Returns False (``data_out`` then holds garbage) if any input
        coordinate is NaN or infinite.
        """
        n = int(n_points)
        inp, out = self._views(data_in, data_out, n)
        if n == 0:      # an empty cloud (legal in ROS): nothing to write
            return True
        T = np.asarray(T_world_scanner, dtype=np.float64)
        M = np.ascontiguousarray(T[:3, :4])         # [R | t]
        R = M[:, :3]
        W = None
        if self.uncertainty != 'none':
            cov6 = np.zeros((6, 6)) if cov_world_scanner is None else cov_world_scanner
            W = point_cov_coefficients(cov6, R, cov_points_scanner)
            if self.uncertainty == 'sigma':
                W = W[[0, 3, 5]]
            W = np.ascontiguousarray(W)
        b = self.block
        if self._scratch is None or self._scratch[0].shape[1] < b:
            self._scratch = (np.empty((4, b)), np.empty((3, b)), np.empty((_MONOMIALS, b)),
                             np.empty((6, b)))
        X, Y, F, V = self._scratch
        X[3] = 1.0
        F[0] = 1.0
        in_xyz = [self._field_view(inp, n, self.in_step, o, d) for o, d in self.in_xyz]
        s = np.dtype(self.precision).itemsize
        out_xyz = np.ndarray((n, 3), dtype=np.dtype(self.precision), buffer=out,
                             strides=(self.out_step, s))
        n_unc = 0 if W is None else W.shape[0]
        out_unc = None
        if n_unc:
            out_unc = np.ndarray((n, n_unc), dtype=np.float32, buffer=out,
                                 offset=self.unc_offset, strides=(self.out_step, 4))
        copies = []
        for i_off, o_off, cnt, dt in self.copies:
            w = dt.itemsize
            src = np.ndarray((n, cnt), dtype=dt, buffer=inp, offset=i_off * w,
                             strides=(self.in_step, w))
            dst = np.ndarray((n, cnt), dtype=dt, buffer=out, offset=o_off * w,
                             strides=(self.out_step, w))
            copies.append((src, dst))
        if n_unc == 0 and self.use_jit and _affine_jit.ready():
            first = copies[0] if copies else (None, None)
            finite = _affine_jit.affine_into(*in_xyz, M, out_xyz, *first)
            for src, dst in copies[1:]:
                np.copyto(dst, src)
            return finite
        finite = True
        matmul, copyto, isfinite = np.matmul, np.copyto, np.isfinite
        for s0 in range(0, n, b):
            s1 = min(n, s0 + b)
            m = s1 - s0
            Xm = X[:, :m]
            for k in range(3):
                copyto(Xm[k], in_xyz[k][s0:s1])
            if not isfinite(Xm[:3].sum()):
                finite = False
                break
            Ym = Y[:, :m]
            matmul(M, Xm, out=Ym)
            for k in range(3):
                copyto(out_xyz[s0:s1, k], Ym[k])
            if n_unc:
                Fm = F[:, :m]
                q = Fm[1:4]              # R p: world axes, relative to the scanner origin
                np.subtract(Ym, M[:, 3:4], out=q)
                np.multiply(q, q, out=Fm[4:7])
                np.multiply(q[0], q[1], out=Fm[7])
                np.multiply(q[0], q[2], out=Fm[8])
                np.multiply(q[1], q[2], out=Fm[9])
                Vm = V[:n_unc, :m]
                matmul(W, Fm, out=Vm)
                if self.uncertainty == 'sigma':
                    np.maximum(Vm, 0.0, out=Vm)
                    np.sqrt(Vm, out=Vm)
                for k in range(n_unc):
                    copyto(out_unc[s0:s1, k], Vm[k], casting='same_kind')
            for src, dst in copies:
                copyto(dst[s0:s1], src[s0:s1])
        return finite

    def output_dtype(self) -> np.dtype:
        """numpy structured dtype of the output layout (itemsize ``out_step``)."""
        names, formats, offsets = [], [], []
        for f in self.out_fields:
            base = np.dtype('<' + NP_FORMAT[f.datatype])
            names.append(f.name)
            formats.append(base if f.count == 1 else np.dtype((base, (f.count,))))
            offsets.append(f.offset)
        return np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                         'itemsize': self.out_step})
