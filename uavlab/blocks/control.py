"""Control blocks: the reference and the position loops, wired by name.

``add_reference`` adds the path (system ``reference``) and says where a
vehicle starts on it; ``add_sliding_mode`` the 2-sliding mode (4.4)-(4.21)
and ``add_pd_position`` the PD (5.13)-(5.15), each reading a 12-state
feedback port (the truth or an estimate's ``estimated_state``; None:
connected later by the caller) and a reference port. Each returns a `Block` of its command ports, whose entries
`uavlab.blocks.logs` names (``ATTITUDE_SETPOINT``, ``ARDRONE_COMMAND``, ...).
"""

from __future__ import annotations

import numpy as np

from uavlab.systems.controllers.pd import PDGains, PDPositionController
from uavlab.systems.controllers.sliding_mode import (
    SlidingModeController,
    SlidingModeParams,
)
from uavlab.systems.references import (
    ReferenceConfig,
    ReferenceSource,
    make_reference,
)
from uavlab.systems.state import POSITION, YAW

from uavlab.blocks.block import Block


def add_reference(builder, config: ReferenceConfig, *, yaw: float = 0.0,
                  name: str = "reference") -> Block:
    """The reference source (system ``name``); signal ``reference`` (9:
    position, velocity, acceleration); ``params["initial_state"]``: level
    and at rest at the path's start, heading ``yaw``."""
    ref = make_reference(config)
    source = builder.AddNamedSystem(name, ReferenceSource(ref))
    x0 = np.zeros(12)
    x0[POSITION] = ref.evaluate(0.0)[0]
    x0[YAW] = yaw
    return Block(systems={"reference": source},
                 outputs={"reference": source.GetOutputPort("reference")},
                 params={"initial_state": x0, "path": ref})


def _loop(builder, name: str, controller, feedback, reference, state_input,
          outputs) -> Block:
    c = builder.AddNamedSystem(name, controller)
    if feedback is not None:
        builder.Connect(feedback, c.GetInputPort(state_input))
    if reference is not None:  # else connected by the caller
        builder.Connect(reference, c.GetInputPort("reference"))
    return Block(systems={"controller": c},
                 outputs={n: c.GetOutputPort(n) for n in outputs})


def add_sliding_mode(builder, params: SlidingModeParams, *, feedback,
                     reference, name: str = "sliding_mode") -> Block:
    """`SlidingModeController` (system ``name``) on ``feedback`` (12) and
    ``reference`` (9; None: either connected later). Signals:
    ``attitude_setpoint`` (5, the outdoor PD's set-point),
    ``ardrone_command`` (4), ``attitude_command`` (4),
    ``virtual_control`` (3)."""
    return _loop(builder, name, SlidingModeController(params), feedback,
                 reference, "estimated_state",
                 ("attitude_setpoint", "ardrone_command", "attitude_command",
                  "virtual_control"))


def add_pd_position(builder, gains: PDGains, *, feedback, reference,
                    name: str = "pd_controller") -> Block:
    """`PDPositionController` (system ``name``) on ``feedback`` (12) and
    ``reference`` (9). Signal: ``command`` (4, the AR.Drone's)."""
    return _loop(builder, name, PDPositionController(gains), feedback,
                 reference, "state", ("command",))
