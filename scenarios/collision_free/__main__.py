"""``python -m scenarios.collision_free``: ``uavlab run collision-free``."""

from scenarios.collision_free import SCENARIO
from uavlab.runner import main

raise SystemExit(main(SCENARIO))
