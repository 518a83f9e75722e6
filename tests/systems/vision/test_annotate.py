import numpy as np

import uavlab.systems.vision.annotate as dut


def test_detections_dotted_red_and_track_solid_yellow():
    rgb = np.full((120, 160, 3), 128, np.uint8)
    out = dut.annotate_frame(rgb, [[40, 60, 30], [110, 60, 30]],
                             (110, 60, 30))
    assert np.array_equal(rgb, np.full_like(rgb, 128))  # input untouched
    red = np.all(out == dut.RED, axis=2)
    yellow = np.all(out == dut.YELLOW, axis=2)
    # Red dots around the left face only count as dotted: gaps on the ring.
    ring = [(int(40 + 18 * np.cos(a)), int(60 + 18 * np.sin(a)))
            for a in np.linspace(0, 2 * np.pi, 200, endpoint=False)]
    on = [red[y, x] for x, y in ring]
    assert 0.1 < np.mean(on) < 0.9
    assert yellow[:, 90:].sum() > 50 and yellow[:, :70].sum() == 0
    # A NaN track draws nothing yellow.
    out = dut.annotate_frame(rgb, [], (np.nan, 1, 1))
    assert not np.any(np.all(out == dut.YELLOW, axis=2))
