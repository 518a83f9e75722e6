"""The one seeding rule of `uavlab.blocks.seeding`."""

import pytest

from uavlab.blocks.seeding import seeded, stream_seed
from uavlab.systems.sensors.gps import GpsParams
from uavlab.systems.sensors.imu import ImuParams


def test_run_seed_zero_keeps_the_stream_ids():
    assert seeded(ImuParams(), 0).seed == ImuParams().seed


def test_streams_never_collide_within_a_run():
    seeds = {stream_seed(run, stream, instance)
             for run in range(5) for stream in range(100)
             for instance in range(10)}
    assert len(seeds) == 5 * 100 * 10


def test_the_run_seed_moves_every_stream():
    for params in (ImuParams(), GpsParams()):
        assert seeded(params, 3).seed != seeded(params, 4).seed
        assert seeded(params, 3).seed == 3000 + params.seed
    assert seeded(ImuParams(), 1, instance=2).seed == 1201
    assert seeded(None, 5) is None


@pytest.mark.parametrize("args", [(-1, 1), (0, 100), (0, 1, 10)])
def test_out_of_range_is_refused(args):
    with pytest.raises(ValueError):
        stream_seed(*args)
