"""Markers of the physics tests (tests/conftest.py pins the GL backend)."""


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: long physics runs (deselect with -m 'not slow')")
