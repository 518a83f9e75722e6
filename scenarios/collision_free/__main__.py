"""``python -m scenarios.collision_free``: `Scenario.main`."""

from scenarios.collision_free import main

main()
