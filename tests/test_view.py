"""3-D views, animation, rattle-space plot, figure 3 and the `--view` / `--plot` options
(matplotlib's Agg backend, set in conftest)."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from matplotlib import animation

from aris_ctrl.cli import main
from aris_ctrl.errors import ArisError
from aris_ctrl.mechanics.kinematics import Kinematics
from aris_ctrl.report import views as view

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def kin(nominal_model):
    return Kinematics(nominal_model)

def _is_png(path, min_bytes=20_000):
    data = path.read_bytes()
    return data[:8] == PNG_MAGIC and len(data) > min_bytes


def test_configuration_geometry(kin, figure2_run):
    """The drawn geometry: pushrods of their length from the stator points, arms reaching
    the flotor's cross flexures, the box holding every cross flexure; at the event the
    highlighted linkage's pushrod and arm are near collinear (90° apart at home)."""
    ev = figure2_run.event
    home = view.Configuration(kin, np.zeros(6))
    cfg = view.Configuration(kin, ev.state)
    P = cfg.points
    Lp = [lk.pushrod_length for lk in kin.model.linkages]
    assert np.allclose(np.linalg.norm(P["A2"] - P["O"], axis=1), Lp, atol=1e-12)
    F1_rigid = cfg.centre + kin.cross_flexures_in_flotor() @ cfg.R.T
    assert np.abs(P["F1"] - F1_rigid).max() < 1e-12
    C = cfg.box_corners()
    local = (P["F1"] - cfg.centre) @ cfg.R
    half = np.abs((C - cfg.centre) @ cfg.R).max(axis=0)
    assert np.all(np.abs(local) <= half + 1e-12)
    a = cfg.margin.actuator
    assert a == ev.actuator
    assert np.degrees(cfg.angle_to_collinear(a)) < 10.0
    assert np.degrees(home.angle_to_collinear(a)) == pytest.approx(90.0, abs=1e-6)


def test_plot_pose_writes_png(kin, tmp_path):
    out = tmp_path / "pose.png"
    fig = view.plot_pose(kin, np.array([0.1, 0.05, -0.02, 0.01, 0.0, 0.02]), out)
    assert _is_png(out)
    assert len(fig.axes) == 2  # the 3-D view and the close-up
    assert not list(tmp_path.glob(".*tmp*"))  # written whole, no temporary left


def test_no_highlight_at_home(kin, tmp_path):
    fig = view.plot_pose(kin, np.zeros(6), tmp_path / "home.png")
    assert len(fig.axes) == 1  # no linkage is nearer its limit than another: no close-up
    assert "every linkage" in view.margin_label(view.Configuration(kin, np.zeros(6)))


def test_plot_times_and_event(kin, figure2_run, tmp_path):
    out = tmp_path / "times.png"
    fig = view.plot_times(kin, figure2_run, [0.0, 2.0], out)
    assert _is_png(out)
    titles = [ax.get_title() for ax in fig.axes]
    assert len(titles) == 3 and "event" in titles[-1]
    assert f"actuator {figure2_run.event.actuator}" in titles[-1]


def test_animation_gif(kin, figure2_run, tmp_path):
    from PIL import Image

    out = view.animate(kin, figure2_run, tmp_path / "run.gif", max_frames=2, dpi=40)
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 3  # 2 frames + the event


def test_animation_mp4_needs_ffmpeg(kin, figure2_run, tmp_path):
    if animation.writers.is_available("ffmpeg"):
        out = view.animate(kin, figure2_run, tmp_path / "run.mp4", max_frames=2, dpi=40)
        assert out.stat().st_size > 0
    else:
        with pytest.raises(ArisError, match="ffmpeg"):
            view.animate(kin, figure2_run, tmp_path / "run.mp4", max_frames=2)
    with pytest.raises(ArisError, match="gif or .mp4"):
        view.animate(kin, figure2_run, tmp_path / "run.avi")


def test_paper_fig3(paper_ctx, figure2_run, tmp_path):
    """Figure 3: PNG and a CSV with the 48 angles and each linkage's margins at the event."""
    from aris_ctrl.paper import run_figures

    (r,) = run_figures(["fig3"], tmp_path, ctx=paper_ctx)
    assert _is_png(r.png)
    ev = figure2_run.event
    assert r.merits["event_actuator"] == r.merits["nearest_actuator_by_kinematics"]
    assert r.merits["event_time_s"] == pytest.approx(ev.time)
    assert r.merits["newton_from_home_vs_simulator_max_angle_difference_rad"] < 1e-9
    assert r.merits["pushrod_arm_angle_from_collinear_deg"] < 10
    lines = r.csv.read_text().splitlines()
    rows = list(csv.DictReader(line for line in lines if not line.startswith("#")))
    assert len(rows) == 8
    angle_cols = [c for c in rows[0] if c.startswith("Q")]
    assert len(angle_cols) == 6
    q = np.array([[float(row[c]) for c in angle_cols] for row in rows]).ravel()
    q_sim = np.array(paper_ctx.plant("low").inverse(ev.state)[0]).ravel()
    assert np.abs(q - q_sim).max() < 1e-9
    tau = np.array([float(row["transmission"]) for row in rows])
    assert tau[ev.actuator - 1] == pytest.approx(0.05, abs=1e-6) and tau.argmin() == ev.actuator - 1


def test_cli_view_and_plot(tmp_path, capsys):
    png = tmp_path / "v.png"
    assert main(["pose", "--translate", "0.1", "0", "0", "--rotate", "0", "2", "0",
                 "--degrees", "--view", str(png)]) == 0
    assert _is_png(png)
    assert main(["pose", "--view", str(png)]) == 2  # exists: not overwritten silently
    plot = tmp_path / "rs.png"  # per-axis limits and the workspace boundary (plot_rattle_space)
    assert main(["rattle-space", "--plot", str(plot), "--rays", "5", "8"]) == 0
    out, err = capsys.readouterr()
    assert _is_png(plot) and "translational workspace" in out and "exists" in err
