"""`uavlab.plotting.save`: every label inside the saved figure."""

import numpy as np

from uavlab.plotting import DPI, figure, save


def test_a_label_widened_by_the_layout_stays_inside_the_figure(tmp_path):
    # Fig. 4-8's shape: four shared-x rows, one of them a near-zero signal
    # on a fixed 0.1-wide axis whose tick labels ("-0.025") are the widest
    fig, axes = figure(4, 1, size=(8.0, 6.5), sharex=True)
    t = np.linspace(0.0, 60.0, 200)
    for ax, label, value in ((axes[0, 0], "φ_d [deg]", np.sin(t)),
                             (axes[1, 0], "θ_d [deg]", 2 * np.sin(t)),
                             (axes[2, 0], "ż_d [m/s]", 0 * t),
                             (axes[3, 0], "ψ̇_d [deg/s]", 0 * t)):
        ax.plot(t, value)
        ax.set_ylabel(label, fontsize=9)
    for ax, span in ((axes[2, 0], 0.1), (axes[3, 0], 5.0)):
        ax.set_ylim(1e-7 - span / 2, 1e-7 + span / 2)  # min_span's
        ax.ticklabel_format(axis="y", useOffset=False, style="plain")
        ax.text(0.01, 0.02, "axis kept wide: a near-zero command is not "
                "magnified", transform=ax.transAxes, fontsize=7)
    axes[0, 0].set_title("Fig. 4-8: trajectory tracking control inputs",
                         fontsize=10)
    axes[-1, 0].set_xlabel("time [s]")
    path = save(fig, tmp_path, "commands")
    assert path.is_file()
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = FigureCanvasAgg(fig).get_renderer()
    assert fig.dpi == DPI
    for ax in fig.axes:
        box = ax.get_tightbbox(renderer)
        assert box.x0 >= 0.0, ax.get_ylabel()
        assert box.x1 <= fig.bbox.width
