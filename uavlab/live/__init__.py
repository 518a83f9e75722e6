"""The live ground station (ch. 2.1.2 and 2.2.2, Figs. 2-3 and 2-4).

``uavlab run <scenario> --live`` paces the simulation at real time and
serves the ground station page (`uavlab.ground_station`: Meshcat's 3-D
view, Plotly live plots, every control below, a map for GPS runs; the
runner makes the `Meshcat` and hands it to the scenario as
``session.meshcat``). This package gives a scenario what the
thesis's Qt ground station and ROS nodes gave, as Drake systems it wires
when ``session.live`` is true:

- `uavlab.live.controls`: `LiveParameters`, the parameter-tuning tab
  (Fig. 2-3, ``rqt_reconfigure``), the command buttons and the manual
  pilot (keys and gamepad), and `register_live_parameters` (their place
  on the page);
- `uavlab.live.adapters`: `CommandSwitch`, `LiveReference`, `TunableLaw`;
- `uavlab.live.scene_plot`: `LivePlot`, plots inside the 3-D scene for a
  Meshcat without the page;
- `uavlab.live.flight`: the parts shared by the flying ground stations
  (`flight_controls`, `add_flight_loop`, `open_flight_page`,
  `GroundStation`);
- `uavlab.live.view`: `frame_live_view`, `fit_camera`;
- `uavlab.live.page_plots`: the page's position, tracking-error and
  attitude plots.

A scenario's own station sits beside it: `uavlab.scenarios._tracking_station`
(``tracking``), `uavlab.scenarios._gps_fusion_station` (``gps-fusion``),
`uavlab.scenarios._haptic_teleop_station` (``haptic-teleop``).
"""
