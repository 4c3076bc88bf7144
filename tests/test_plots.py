"""The shared figure helpers refuse what a reader could not read."""

import numpy as np
import pytest

from flutter_env.plots import COLUMN_WIDTH, figure, figure_legend, missing_labels, save


def test_an_unlabelled_axis_is_refused_by_name(tmp_path):
    fig, axes = figure(COLUMN_WIDTH, 2.0, 1, 2)
    for ax in axes[0]:
        ax.plot([0, 1], [0, 1])
        ax.set_xlabel("s (semichords)")
    axes[0, 0].set_ylabel("theta (rad)")
    axes[0, 1].set_title("plunge")
    with pytest.raises(ValueError, match=r"axes 1 \(plunge\): no y label"):
        save(fig, tmp_path / "bad.png")
    assert not (tmp_path / "bad.png").exists()


def test_shared_labels_count_and_the_pdf_is_written_beside_the_png(tmp_path):
    fig, axes = figure(COLUMN_WIDTH, 3.0, 2, 1, sharex=True)
    axes[0, 0].plot([0, 1], [1, 0])
    axes[1, 0].plot([0, 1], [0, 1])
    axes[1, 0].set_xlabel("s (semichords)")  # shared with the upper panel
    axes[0, 0].set_ylabel("h (chords)")
    axes[1, 0].set_ylabel("theta (rad)")
    save(fig, tmp_path / "good.png")
    assert (tmp_path / "good.png").stat().st_size > 0 and (tmp_path / "good.pdf").read_bytes()[:4] == b"%PDF"
    # saved again, the same bytes (no creation date): regenerated figures change only with their content
    save(fig, tmp_path / "again.png")
    assert (tmp_path / "again.pdf").read_bytes() == (tmp_path / "good.pdf").read_bytes()


def test_a_colour_bar_needs_its_quantity():
    fig, axes = figure()
    image = axes[0, 0].imshow(np.eye(3))
    axes[0, 0].set(xlabel="V", ylabel="H (chords)")
    colorbar = fig.colorbar(image, ax=axes[0, 0])
    assert missing_labels(fig) == ["axes 1 (untitled): colour bar without a label"]
    colorbar.set_label("pitch reduction (%)")
    assert missing_labels(fig) == []


def test_a_legend_over_the_data_is_refused(tmp_path):
    fig, axes = figure(COLUMN_WIDTH, 2.0)
    x = np.linspace(0.0, 1.0, 200)
    axes[0, 0].plot(x, np.ones_like(x), label="a line under its legend")
    axes[0, 0].set(xlabel="s (semichords)", ylabel="theta (rad)", ylim=(0.9, 1.1))
    axes[0, 0].legend(loc="center")
    with pytest.raises(ValueError, match="legend covers the data"):
        save(fig, tmp_path / "covered.png")
    axes[0, 0].legend(loc="lower left")  # clear of the line
    save(fig, tmp_path / "clear.png")


def test_mixed_angle_units_and_text_off_the_canvas_are_refused(tmp_path):
    fig, axes = figure(COLUMN_WIDTH, 2.0, 1, 2)
    for ax, unit in zip(axes[0], ("rad", "deg")):
        ax.plot([0, 1], [0, 1])
        ax.set(xlabel="s (semichords)", ylabel=f"pitch ({unit})")
    with pytest.raises(ValueError, match="degrees and in radians"):
        save(fig, tmp_path / "mixed.png")
    fig, axes = figure(COLUMN_WIDTH, 2.0)
    axes[0, 0].plot([0, 1], [0, 1])
    axes[0, 0].set(xlabel="s (semichords)", ylabel="theta (rad)", title="a title far too long " * 8)
    with pytest.raises(ValueError, match="runs off the canvas"):
        save(fig, tmp_path / "clipped.png")


def test_a_figure_legend_of_long_labels_takes_fewer_columns_and_stays_on_the_canvas(tmp_path):
    labels = [f"controller {i}, trained on randomised hardware" for i in range(6)]

    def lines():
        fig, axes = figure(COLUMN_WIDTH, 3.0)
        drawn = [axes[0, 0].plot([0, 1], [i, i + 1])[0] for i in range(len(labels))]
        axes[0, 0].set(xlabel="s (semichords)", ylabel="theta (rad)")
        return fig, drawn

    fig, drawn = lines()
    fig.legend(drawn, labels, loc="outside upper center", ncols=6)  # six long labels side by side
    with pytest.raises(ValueError, match="legend runs off the canvas"):
        save(fig, tmp_path / "wide.png")
    fig, drawn = lines()
    figure_legend(fig, drawn, labels, most=6)
    save(fig, tmp_path / "fits.png")
