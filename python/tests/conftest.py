"""pytest settings for the package's tests."""


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "slow: needs packages the test command does not install (Stable-Baselines3 and "
        "PyTorch); scripts/test-sb3.sh runs them")
