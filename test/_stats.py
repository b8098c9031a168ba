"""Statistical assertions shared by the tests."""
import numpy as np


def assert_cov_close(sample_cov, cov, tol=0.05):
    """Whitened comparison: L^-1 S L^-T is the identity within ``tol`` (sampling noise)."""
    L = np.linalg.cholesky(cov)
    W = np.linalg.solve(L, np.linalg.solve(L, sample_cov).T)
    np.testing.assert_allclose(W, np.eye(len(cov)), atol=tol)
