import pytest

from vectorpilot.vehicle import VEHICLES, load_vehicle


@pytest.fixture(params=VEHICLES)
def params(request):
    """Each test taking `params` runs for both airframes."""
    return load_vehicle(request.param)
