import pytest

from tiltlog.metrics import kernels


@pytest.fixture(params=["numpy", "numba"])
def backend(request, monkeypatch):
    """Runs a test with the metrics on each backend, whatever the size of its data."""
    monkeypatch.setattr(kernels, "use_numba", lambda work: request.param == "numba")
    return request.param
