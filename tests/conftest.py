import pytest

from vectorpilot.vehicle import VEHICLES, load_vehicle


@pytest.fixture(params=VEHICLES)
def params(request):
    """Each test taking `params` runs for both airframes."""
    return load_vehicle(request.param)


@pytest.fixture(scope="session")
def fanout():
    """The embedded Ray (two workers) that tests fanning out trials share: one start-up."""
    from vectorpilot.fanout import FanOut

    with FanOut(workers=2) as jobs:
        yield jobs


@pytest.fixture(scope="session")
def ray_cluster(tmp_path_factory):
    """A two-node Ray cluster on loopback only (tests/loopback_cluster.py), shared by the tests
    that run commands with `--address`; ended with everything it started."""
    from loopback_cluster import LoopbackCluster, LoopbackNamespace, namespaces_available

    if not namespaces_available():
        pytest.skip("needs unshare and nsenter (util-linux) for a loopback-only network namespace")
    namespace = LoopbackNamespace()
    try:
        yield LoopbackCluster(namespace, tmp_path_factory.mktemp("ray"))
    finally:  # ends every process of the cluster at once (the namespace's PID 1 goes)
        namespace.close()
