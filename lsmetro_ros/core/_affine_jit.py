"""The globalizer's point loop compiled with numba: one pass over the cloud.

:meth:`lsmetro_ros.core.globalize.CloudTransformer.transform` spends its time in numpy's
separate passes (casts in, a matrix product, strided writes, the pass-through copy: about a
dozen loops per block).  :func:`affine_into` does the same work in one loop per point, over
both cores: it reads each input point once and writes each output point once, so it runs
near the memory-bandwidth bound.  Same arithmetic as the numpy path (``R p + t`` in float64,
then the output precision), same outputs to the last bit or an ulp.

numba is optional: :func:`available` is False without it (or with ``LSMETRO_JIT=0``), and
the numpy path runs instead.  Compiled code is cached on disk (numba's ``cache=True``, in
``core/__pycache__``; ``scripts/setup.sh`` fills it), so a process loads it in about a
second; :func:`warm_up` compiles or loads the common layouts (the globalizer node calls it
as it starts), and until it has run the transform takes the numpy path.
"""
from __future__ import annotations

import os

import numpy as np

_KERNEL = None
_STATE = {'tried': False, 'error': '', 'ready': False, 'threads': 1}

# input coordinate types the kernel takes (others: the numpy path)
JIT_INPUT_TYPES = (np.dtype('<f4'), np.dtype('<f8'))


def _build():
    import numba as nb

    # OpenMP (libgomp, which the set-up installs for open3d) or numba's own work queue; not
    # TBB, whose wheel here is older than numba wants (a warning at every first use)
    nb.config.THREADING_LAYER_PRIORITY = ['omp', 'workqueue', 'tbb']

    @nb.njit(parallel=True, cache=True, nogil=True)
    def kernel(x, y, z, M, out, src, dst, chunk):   # pragma: no cover - compiled
        n = x.shape[0]
        ncopy = src.shape[1]
        nchunks = (n + chunk - 1) // chunk
        bad = np.zeros(nchunks, dtype=np.uint8)
        m00, m01, m02, m03 = M[0, 0], M[0, 1], M[0, 2], M[0, 3]
        m10, m11, m12, m13 = M[1, 0], M[1, 1], M[1, 2], M[1, 3]
        m20, m21, m22, m23 = M[2, 0], M[2, 1], M[2, 2], M[2, 3]
        for c in nb.prange(nchunks):
            lo = c * chunk
            hi = min(n, lo + chunk)
            for i in range(lo, hi):
                px = np.float64(x[i])
                py = np.float64(y[i])
                pz = np.float64(z[i])
                if not (np.isfinite(px) and np.isfinite(py) and np.isfinite(pz)):
                    bad[c] = 1
                out[i, 0] = m00 * px + m01 * py + m02 * pz + m03
                out[i, 1] = m10 * px + m11 * py + m12 * pz + m13
                out[i, 2] = m20 * px + m21 * py + m22 * pz + m23
                for k in range(ncopy):
                    dst[i, k] = src[i, k]
        return bad.sum() == 0

    return kernel


def available() -> bool:
    """True when the compiled kernel can be used (numba importable, ``LSMETRO_JIT`` != 0)."""
    global _KERNEL
    if os.environ.get('LSMETRO_JIT', '1') == '0':
        return False
    if not _STATE['tried']:
        _STATE['tried'] = True
        try:
            _KERNEL = _build()
        except Exception as e:  # noqa: BLE001 - numba missing or broken: numpy path
            _STATE['error'] = f'{type(e).__name__}: {e}'
            _KERNEL = None
    return _KERNEL is not None


def set_threads(n: int) -> int:
    """Threads of the kernel's parallel loop (default 1; ``n`` <= 0: every core numba
    sees).  On a 2-core machine shared with DDS and other nodes one thread gave the lowest
    latency (docs/globalizer.md).  Returns the number in force."""
    n = int(n)
    if n <= 0:
        import numba

        n = int(numba.config.NUMBA_NUM_THREADS)
    _STATE['threads'] = n
    return n


def threads() -> int:
    """Threads the kernel runs on (:func:`set_threads`)."""
    return _STATE['threads']


def ready() -> bool:
    """True once :func:`warm_up` has compiled (or loaded) the kernel: callers that must not
    stall on a compilation (the node's first cloud) use the numpy path until then."""
    return _STATE['ready']


def affine_into(x, y, z, M, out, src=None, dst=None, *, chunk: int = 65536) -> bool:
    """``out[i] = M[:, :3] @ (x[i], y[i], z[i]) + M[:, 3]`` and ``dst[i] = src[i]``.

    ``x``, ``y``, ``z``: (n,) strided views of the input coordinates (float32 or float64);
    ``M``: (3, 4) float64; ``out``: (n, 3) strided float32/float64 view of the output;
    ``src``/``dst``: (n, k) strided unsigned-integer views of one pass-through copy (or
    None).  Returns False if any input coordinate is NaN or infinite (``out`` then holds
    the transform of those values, which the caller discards).
    """
    import numba

    if src is None:
        src = dst = np.empty((x.shape[0], 0), dtype=np.uint8)
    numba.set_num_threads(min(_STATE['threads'], numba.config.NUMBA_NUM_THREADS))
    return bool(_KERNEL(x, y, z, np.ascontiguousarray(M, dtype=np.float64), out, src, dst,
                        int(chunk)))


def warm_up() -> bool:
    """Compile (or load from the cache) the kernel for the usual layouts: float32 x y z in,
    float64 or float32 out, a 4-byte pass-through field or none.  Returns :func:`available`."""
    if not available():
        return False
    n, step = 8, 16
    raw = np.zeros(n * step, dtype=np.uint8)
    M = np.hstack([np.eye(3), np.zeros((3, 1))])
    xs = [np.ndarray((n,), dtype='<f4', buffer=raw, offset=4 * k, strides=(step,))
          for k in range(3)]
    src = np.ndarray((n, 1), dtype='<u4', buffer=raw, offset=12, strides=(step, 4))
    for prec, ostep in (('<f8', 28), ('<f4', 16)):
        buf = np.zeros(n * ostep, dtype=np.uint8)
        s = np.dtype(prec).itemsize
        out = np.ndarray((n, 3), dtype=prec, buffer=buf, strides=(ostep, s))
        dst = np.ndarray((n, 1), dtype='<u4', buffer=buf, offset=3 * s, strides=(ostep, 4))
        affine_into(*xs, M, out, src, dst)
        affine_into(*xs, M, out)
    _STATE['ready'] = True
    return True


def status() -> str:
    """'numba <version>' when compiled, else why the numpy path runs."""
    if os.environ.get('LSMETRO_JIT', '1') == '0':
        return 'numpy (LSMETRO_JIT=0)'
    if available():
        import numba

        return f'numba {numba.__version__}'
    return f'numpy ({_STATE["error"] or "numba not available"})'
