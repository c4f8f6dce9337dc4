"""Fixtures of the broker tests (helpers live in broker_cluster.py, a uniquely named module)."""
from broker_cluster import cluster  # noqa: F401 - the fixture
