"""``python -m uavlab.scenarios.collision_free``: ``uavlab run collision-free``."""

from uavlab.runner import main
from uavlab.scenarios.collision_free import SCENARIO

raise SystemExit(main(SCENARIO))
