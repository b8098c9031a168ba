"""The globalizer's point loop compiled with numba: one pass over the cloud.

:meth:`lsmetro_ros.core.cloud_transform.CloudTransformer.transform` spends its time in numpy's
separate passes (casts in, a matrix product, strided writes, the pass-through copy: about a
dozen loops per block).  :func:`affine_into` does the same work in one loop per point: it
reads each input point once and writes each output point once, so it runs near the
memory-bandwidth bound.  With :func:`set_threads` > 1 the cloud is cut in chunks that the
calling thread and sleeping helper threads take in turn (no OpenMP: its worker threads spin
after each loop and took the cores from the DDS threads of a 2-core machine); a helper that
is not scheduled in time leaves its chunks to the caller, so a busy machine degrades to the
one-thread time instead of waiting.  Same arithmetic as the numpy path (``R p + t`` in float64,
then the output precision), same outputs to the last bit or an ulp.

numba is optional: :func:`available` is False without it (or with ``LSMETRO_JIT=0``), and
the numpy path runs instead.  Compiled code is cached on disk (numba's ``cache=True``, in
``core/__pycache__``; ``scripts/setup.sh`` fills it), so a process loads it in about a
second; :func:`warm_up` compiles or loads the common layouts (the globalizer node calls it
as it starts), and until it has run the transform takes the numpy path.
"""
from __future__ import annotations

import itertools
import os
import queue
import threading

import numpy as np

_KERNEL = None
_STATE = {'tried': False, 'error': '', 'ready': False, 'threads': 1}

#: threads of the point loop by default (the globalizer's ``compute_threads``, lsmetro
#: globalize, the benchmark): docs/globalizer.md
DEFAULT_THREADS = 2

#: points per chunk of the threaded loop (about 0.4 ms of work on one core here)
CHUNK = 65536

# input coordinate types the kernel takes (others: the numpy path)
JIT_INPUT_TYPES = (np.dtype('<f4'), np.dtype('<f8'))


def _build():
    import numba as nb

    @nb.njit(cache=True, nogil=True)
    def kernel(x, y, z, M, out, src, dst):   # pragma: no cover - compiled
        # range(n) from 0: numba then knows i >= 0 and skips the negative-index wraparound
        # (a loop over range(lo, hi) ran 20 % slower); chunks come as slices
        ok = True
        ncopy = src.shape[1]
        m00, m01, m02, m03 = M[0, 0], M[0, 1], M[0, 2], M[0, 3]
        m10, m11, m12, m13 = M[1, 0], M[1, 1], M[1, 2], M[1, 3]
        m20, m21, m22, m23 = M[2, 0], M[2, 1], M[2, 2], M[2, 3]
        for i in range(x.shape[0]):
            px = np.float64(x[i])
            py = np.float64(y[i])
            pz = np.float64(z[i])
            if not (np.isfinite(px) and np.isfinite(py) and np.isfinite(pz)):
                ok = False
            out[i, 0] = m00 * px + m01 * py + m02 * pz + m03
            out[i, 1] = m10 * px + m11 * py + m12 * pz + m13
            out[i, 2] = m20 * px + m21 * py + m22 * pz + m23
            for k in range(ncopy):
                dst[i, k] = src[i, k]
        return ok

    return kernel


class _Job:
    """One call's chunks, shared by the calling thread and the helpers: each takes the next
    chunk until none is left (a helper that wakes late finds none and does nothing), and
    the caller waits only for chunks already being worked on."""

    def __init__(self, fn, n_chunks: int):
        self.fn, self.n = fn, n_chunks
        self._next = itertools.count()      # next() on a count is atomic under the GIL
        self._lock = threading.Lock()
        self._done = 0
        self.ok = True
        self.error: BaseException | None = None
        self.finished = threading.Event()

    def work(self) -> None:
        while True:
            c = next(self._next)
            if c >= self.n:
                return
            try:
                ok = bool(self.fn(c))
            except BaseException as e:  # noqa: BLE001 - handed to the caller
                ok, self.error = False, e
            with self._lock:
                self.ok = self.ok and ok
                self._done += 1
                if self._done == self.n:
                    self.finished.set()


class _Pool:
    """Helper threads for :func:`affine_into` (daemons that sleep on a queue: no spinning,
    so an idle pool costs nothing to the DDS threads of the process)."""

    def __init__(self):
        self.queues: list[queue.SimpleQueue] = []

    def resize(self, n_helpers: int) -> None:
        while len(self.queues) < n_helpers:
            q: queue.SimpleQueue = queue.SimpleQueue()
            threading.Thread(target=self._loop, args=(q,), daemon=True,
                             name=f'lsmetro-affine-{len(self.queues) + 1}').start()
            self.queues.append(q)

    @staticmethod
    def _loop(q) -> None:
        while True:
            job = q.get()
            job.work()

    def run(self, fn, n_chunks: int, n_helpers: int) -> bool:
        job = _Job(fn, n_chunks)
        for q in self.queues[:n_helpers]:
            q.put(job)
        job.work()
        job.finished.wait()
        if job.error is not None:
            raise job.error
        return job.ok


_POOL = _Pool()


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
    """Threads of the point loop (``n`` <= 0: one per core this process may run on).  The
    calling thread always works; ``n - 1`` helper threads share the chunks with it.
    Returns the number in force."""
    n = int(n)
    if n <= 0:
        n = len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else \
            (os.cpu_count() or 1)
    _STATE['threads'] = n
    return n


def threads() -> int:
    """Threads the kernel runs on (:func:`set_threads`)."""
    return _STATE['threads']


def ready() -> bool:
    """True once :func:`warm_up` has compiled (or loaded) the kernel: callers that must not
    stall on a compilation (the node's first cloud) use the numpy path until then."""
    return _STATE['ready']


def affine_into(x, y, z, M, out, src=None, dst=None, *, chunk: int = CHUNK) -> bool:
    """``out[i] = M[:, :3] @ (x[i], y[i], z[i]) + M[:, 3]`` and ``dst[i] = src[i]``.

    ``x``, ``y``, ``z``: (n,) strided views of the input coordinates (float32 or float64);
    ``M``: (3, 4) float64; ``out``: (n, 3) strided float32/float64 view of the output;
    ``src``/``dst``: (n, k) strided unsigned-integer views of one pass-through copy (or
    None).  Returns False if any input coordinate is NaN or infinite (``out`` then holds
    the transform of those values, which the caller discards).  Runs on :func:`threads`
    threads in chunks of ``chunk`` points.
    """
    n = x.shape[0]
    if src is None:
        src = dst = np.empty((n, 0), dtype=np.uint8)
    M = np.ascontiguousarray(M, dtype=np.float64)
    n_chunks = max(1, -(-n // int(chunk)))
    n_threads = min(_STATE['threads'], n_chunks)
    if n_threads <= 1:
        return bool(_KERNEL(x, y, z, M, out, src, dst))

    def one(c):
        s = slice(c * chunk, min(n, (c + 1) * chunk))
        return _KERNEL(x[s], y[s], z[s], M, out[s], src[s], dst[s])

    _POOL.resize(n_threads - 1)
    return _POOL.run(one, n_chunks, n_threads - 1)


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
