"""Free paths (waypoints, turns, arcs), path files, recorded motion and walking sway, without
the simulator (cocarry_env.paths.waypoints, path_files, recorded_path, sway)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cocarry_env.errors import ConfigError
from cocarry_env.paths.files import load_path, read_waypoints
from cocarry_env.paths.paper import REST, HumanPath, PathConfig, PathPlan
from cocarry_env.paths.recorded import RecordedPathConfig, RecordingError, read_bvh, read_csv, write_csv
from cocarry_env.paths.sway import SwayConfig, sway_figures, walk_sway
from cocarry_env.paths.waypoints import SampledPath, Waypoint, WaypointPathConfig, WaypointPlan, build_path

EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"
DT = 0.001

TURN_AND_ARC = WaypointPathConfig(waypoints=(
    Waypoint(t=0.5), Waypoint(t=3.0, x=-0.6, name="back"),
    Waypoint(t=5.0, x=-0.6, yaw=math.pi / 2, name="turn"),
    Waypoint(t=9.0, x=-1.2, y=-0.6, yaw=math.pi / 2, arc=math.pi / 2)), end_hold=0.5)


def _t(path, step=DT):
    return np.arange(0.0, path.duration + 0.5, step)


# ------------------------------------------------------------------------------ waypoints
def test_waypoint_path_reaches_each_waypoint_at_rest():
    plan = WaypointPlan(TURN_AND_ARC)
    for w in TURN_AND_ARC.waypoints:
        p, v, a, yaw, rate = plan.evaluate(np.array([w.t]))
        np.testing.assert_allclose(p[0], [w.x, w.y, w.z], atol=1e-12)
        assert yaw[0] == pytest.approx(w.yaw, abs=1e-12)
        np.testing.assert_allclose(np.r_[v[0], a[0], rate], 0.0, atol=1e-12)


def test_derivatives_match_the_positions():
    plan = WaypointPlan(TURN_AND_ARC)
    t = _t(plan, 1e-4)
    p, v, a, yaw, rate = plan.evaluate(t)
    np.testing.assert_allclose(np.gradient(p, t, axis=0), v, atol=2e-5)
    np.testing.assert_allclose(np.gradient(v, t, axis=0), a, atol=2e-3)
    np.testing.assert_allclose(np.gradient(yaw, t), rate, atol=2e-5)


def test_turn_on_the_spot_and_the_arc():
    plan = WaypointPlan(TURN_AND_ARC)
    turn = plan.positions(np.linspace(3.0, 5.0, 50))
    np.testing.assert_allclose(turn, np.tile([-0.6, 0.0, 0.0], (50, 1)), atol=1e-12)  # in place
    arc = plan.positions(np.linspace(5.0, 9.0, 200))
    # a clockwise quarter circle from (-0.6, 0) to (-1.2, -0.6): centre (-0.6, -0.6), r 0.6
    np.testing.assert_allclose(np.hypot(arc[:, 0] + 0.6, arc[:, 1] + 0.6), 0.6, atol=1e-12)


def test_labels_name_each_segment():
    path = build_path(TURN_AND_ARC, DT)
    assert path.label_names == ("rest", "back", "turn", "arc_3")
    assert path.sub_movement_names == ("back", "turn", "arc_3")
    assert path.labels(np.array([0.2, 1.0, 4.0, 6.0, 9.2])).tolist() == [REST, 1, 2, 3, REST]
    spans = path.sub_movement_spans
    assert spans["turn"][0] == pytest.approx(3.0) and spans["turn"][1] == pytest.approx(5.0, abs=DT)


def test_the_label_at_one_time_is_the_labels_at_that_time():
    """WaypointPlan.label and SampledPath.label (scalar, what the env asks every step) give the
    vectorised labels, on a fine grid, at every waypoint's time and a hair either side."""
    path, plan = build_path(TURN_AND_ARC, DT), WaypointPlan(TURN_AND_ARC)
    edges = [w.t + d for w in TURN_AND_ARC.waypoints for d in (-1e-12, 0.0, 1e-12)]
    t = np.r_[-0.1, np.arange(0.0, path.duration + 0.3, 0.0007), edges, path.duration, path.duration - 1e-12]
    for p in (path, plan):
        assert [p.label(x) for x in t] == p.labels(t).tolist()
    assert {path.label(x) for x in t} == {REST, 1, 2, 3}


def test_the_papers_path_is_followed_exactly_and_others_sampled():
    paper = build_path(PathConfig(), DT)
    assert type(paper) is HumanPath and isinstance(paper, PathPlan) and not paper.turns
    assert paper.heading(3.0) == 0.0 and paper.plan_table().samples is None
    free = build_path(TURN_AND_ARC, DT)
    assert isinstance(free, SampledPath) and isinstance(free, PathPlan) and free.turns
    t = np.arange(0, 9001) * DT  # on the samples, the sampled plan is the analytic one
    plan = WaypointPlan(TURN_AND_ARC)
    np.testing.assert_allclose(free.positions(t), plan.positions(t), atol=1e-15)
    np.testing.assert_allclose(free.headings(t), plan.headings(t), atol=1e-15)
    assert free.heading(9.0 + 1e-12) == pytest.approx(math.pi / 2)
    out = np.empty(3)
    for tk in (0.0, 2.0005, 7.25, 100.0):  # the scalar queries interpolate like the vectorised
        np.testing.assert_allclose(free.position(tk, out), free.positions(np.array(tk)), atol=1e-15)
        np.testing.assert_allclose(free.velocity(tk), free.velocities(np.array(tk)), atol=1e-15)
        assert free.yaw_rate(tk) == pytest.approx(float(free.yaw_rates(np.array(tk))), abs=1e-15)


@pytest.mark.parametrize(("waypoints", "match"), [
    ((Waypoint(t=0.0, x=0.1), Waypoint(t=1.0)), "first waypoint is the human's start"),
    ((Waypoint(t=1.0), Waypoint(t=1.0, x=-0.1)), "times must increase"),
    ((Waypoint(t=0.0), Waypoint(t=2.0, yaw=1.0, arc=1.0)), "an arc needs a chord"),
    ((Waypoint(t=0.0), Waypoint(t=1.0, x=-5.0)), "planar speed reaches 9.38 m/s"),
    ((Waypoint(t=0.0), Waypoint(t=1.0, yaw=30.0)), "yaw rate"),
    ((Waypoint(t=0.0),), "at least two"),
])
def test_bad_waypoint_paths_are_refused(waypoints, match):
    with pytest.raises(ConfigError, match=match):
        WaypointPathConfig(waypoints=waypoints)


def test_bad_waypoints_are_refused():
    with pytest.raises(ConfigError, match="Waypoint.t must be finite and >= 0"):
        Waypoint(t=-1.0)
    with pytest.raises(ConfigError, match="Waypoint.x must be finite"):
        Waypoint(t=1.0, x=math.nan)
    with pytest.raises(ConfigError, match="arc must lie within"):
        Waypoint(t=1.0, x=1.0, arc=7.0)
    with pytest.raises(ConfigError, match="other than 'rest'"):
        Waypoint(t=1.0, name="rest")


def test_pace_and_floor_room():
    fast = TURN_AND_ARC.paced(2.0)
    assert fast.waypoints[-1].t == pytest.approx(4.5)
    assert fast.pace()["speed"] == pytest.approx(2.0 * TURN_AND_ARC.pace()["speed"], rel=1e-3)
    low = WaypointPathConfig(waypoints=(Waypoint(t=0.0), Waypoint(t=2.0, z=-0.1), Waypoint(t=4.0)))
    assert low.down == pytest.approx(0.1) and not low.turns
    assert PathConfig().paced(2.0).speed == 0.5 and PathConfig().pace()["vertical_speed"] == 0.12


# ------------------------------------------------------------------------------ YAML files
def test_the_example_corner_file():
    cfg = load_path(EXAMPLES / "corner.yaml")
    assert isinstance(cfg, WaypointPathConfig) and cfg.turns
    assert cfg.waypoints[2].yaw == pytest.approx(math.pi / 2)
    assert WaypointPlan(cfg).end_offset.tolist() == pytest.approx([-1.0, -0.8, 0.0])


@pytest.mark.parametrize(("text", "match"), [
    ("", "empty file"),
    ("waypoints: [\n", "not valid YAML"),
    ("- 1\n- 2\n", "expected a mapping with 'waypoints'"),
    ("waypoints: []\n", "non-empty list"),
    ("waypoints:\n  - {t: 0}\n  - {t: 2, x: -0.1, yaw: 90}\n", r"unknown keys \['yaw'\].*degrees"),
    ("waypoints:\n  - {x: 0}\n", "waypoint 0 must be a mapping with at least t"),
    ("waypoints:\n  - {t: 0}\n  - {t: 2, yaw_deg: ninety}\n", "yaw_deg must be a number"),
    ("waypoints:\n  - {t: 0}\n  - {t: 2, x: abc}\n", "waypoint 1: Waypoint.x must be a real number"),
    ("waypoints:\n  - {t: 0}\n  - {t: 2}\nspeed: 1\n", r"unknown keys \['speed'\]"),
])
def test_broken_yaml_files_are_refused(tmp_path, text, match):
    f = tmp_path / "p.yaml"
    f.write_text(text)
    with pytest.raises(RecordingError, match=match):
        read_waypoints(f)


def test_unknown_or_missing_files_are_refused(tmp_path):
    with pytest.raises(RecordingError, match="unknown type .txt"):
        load_path(tmp_path / "p.txt")
    with pytest.raises(RecordingError, match="does not exist"):
        load_path(tmp_path / "none.yaml")
    with pytest.raises(RecordingError, match="does not exist"):
        load_path(tmp_path / "none.csv")


# ------------------------------------------------------------------------------ recordings
def test_the_example_recording_is_placed_at_the_start():
    cfg = load_path(EXAMPLES / "walk_turn_stop.csv")
    assert isinstance(cfg, RecordedPathConfig) and cfg.turns
    plan = cfg.plan()
    np.testing.assert_allclose(plan.positions(np.array([0.0]))[0], 0.0, atol=1e-12)
    assert plan.headings(np.array([0.0]))[0] == pytest.approx(0.0, abs=1e-12)
    # in the recording's frame it walks back along its 30 deg heading: here along -x
    p = plan.positions(np.array([5.0]))[0]
    assert p[0] == pytest.approx(-0.8, abs=0.01) and abs(p[1]) < 0.01
    assert plan.headings(np.array([12.0]))[0] == pytest.approx(math.pi / 2, abs=1e-3)
    path = build_path(cfg, DT)
    assert path.label_names == ("rest", "recorded")
    assert path.label(0.3) == REST and path.label(3.0) == 1 and path.label(11.0) == REST
    assert "samples=1500" in repr(cfg)


def _csv(tmp_path, text):
    f = tmp_path / "rec.csv"
    f.write_text(text)
    return f


_T = "\n".join(f"{0.02 * k:.2f},{-0.01 * k:.3f},0,0" for k in range(20))  # 50 Hz, 0.5 m/s


@pytest.mark.parametrize(("text", "match"), [
    ("", "empty file"),
    ("# only a comment\n", "empty file"),
    ("time,x\n0,0\n", r"missing columns \['y'\]"),
    ("time,x,y,heading\n0,0,0,0\n", r"unknown columns \['heading'\]"),
    ("time,x,y\n", "no samples"),
    ("time,x,y\n0,0,0\n0.1,0,0\n", "at least 4"),
    ("time,x,y,z\n" + _T.replace("0.06,-0.030", "0.06,nan"), "column x is NaN or infinite at sample 3"),
    ("time,x,y,z\n" + _T.replace("0.10,", "0.04,"), "time is not strictly increasing at sample 5"),
    ("time,x,y,z\n" + _T.replace("0.08,-0.040,0", "0.08,-0.040"), "line 6 has 3 fields"),
    ("time,x,y,z\n" + _T.replace("-0.020", "two"), "line 4 holds a non-number"),
    ("# units: mm\ntime,x,y\n" + "\n".join(f"{0.02 * k:.2f},{-10 * min(max(k - 5, 0), 10)},0"
                                        for k in range(20)), None),
    ("time,x,y\n" + "\n".join(f"{0.02 * k:.2f},{-10 * k},0" for k in range(20)), "planar speed reaches"),
    ("time,x,y\n" + "\n".join(f"{0.1 * k:.1f},{-0.01 * k},0" for k in range(20)), r"lowpass .* \(0, 5\) Hz"),
    ("time,x,y\n" + "\n".join(f"{0.02 * k:.2f},{-0.01 * k},0" for k in range(12)), "too few to low-pass"),
    ("# units: inch\ntime,x,y\n0,0,0\n", "unknown units 'inch'"),
    ("time,x,y,yaw,yaw_deg\n0,0,0,0,0\n", "give the heading once"),
    ("time,x,y,left_hand_x\n" + _T.replace(",0,0", ",0,nan", 1), "left_hand_x is NaN"),
])
def test_broken_recordings_are_refused(tmp_path, text, match):
    f = _csv(tmp_path, text)
    if match is None:  # millimetres declared: read, and 10 mm per 20 ms is 0.5 m/s
        cfg = read_csv(f)
        assert cfg.x[-1] == pytest.approx(-0.1)
        return
    with pytest.raises(RecordingError, match=match):
        read_csv(f)


def test_recordings_with_gaps_or_cut_mid_walk_are_refused(tmp_path):
    still = "\n".join(f"{0.01 * k:.2f},0,0" for k in range(100))
    after = "\n".join(f"{11 + 0.01 * k:.2f},0,0" for k in range(20))
    gap = _csv(tmp_path, "time,x,y\n" + still + "\n" + after)
    with pytest.raises(RecordingError, match="a gap of 10 s before sample 100"):
        read_csv(gap)
    walking = "\n".join(f"{0.01 * k:.2f},{-0.01 * k:.3f},0" for k in range(100))  # 1 m/s throughout
    with pytest.raises(RecordingError, match="starts while walking"):
        read_csv(_csv(tmp_path, "time,x,y\n" + walking))
    stops_late = "\n".join(f"{0.01 * k:.2f},{-0.01 * max(k - 50, 0):.3f},0" for k in range(100))
    with pytest.raises(RecordingError, match="ends while walking"):
        read_csv(_csv(tmp_path, "time,x,y\n" + stops_late))


def test_csv_header_quirks(tmp_path):
    rows = "\n".join(f"{0.02 * k:.2f},0,0" for k in range(20))
    with pytest.raises(RecordingError, match=r"columns \['x'\] appear more than once"):
        read_csv(_csv(tmp_path, "time,x,x\n" + rows))
    f = tmp_path / "bom.csv"
    f.write_text("time,x,y\n" + rows, encoding="utf-8-sig")  # as spreadsheets save it
    assert read_csv(f).time[-1] == pytest.approx(0.38)


def test_hand_columns_are_checked_and_listed(tmp_path):
    rows = "\n".join(f"{0.02 * k:.2f},{-0.01 * min(max(k - 5, 0), 10):.3f},0,0.3,0.2,1.0" for k in range(20))
    cfg = read_csv(_csv(tmp_path, "time,x,y,left_hand_x,left_hand_y,left_hand_z\n" + rows))
    assert cfg.extra_columns == ("left_hand_x", "left_hand_y", "left_hand_z")


def test_write_csv_round_trips(tmp_path):
    plan = WaypointPlan(TURN_AND_ARC)
    t = np.arange(0.0, 9.5, 0.01)
    write_csv(tmp_path / "r.csv", t, plan.positions(t) + [1.0, 2.0, 0.9], plan.headings(t))
    exact = read_csv(tmp_path / "r.csv", end_hold=0.0, lowpass=None).plan()
    np.testing.assert_allclose(exact.positions(t), plan.positions(t), atol=1e-6)  # the spline's error
    np.testing.assert_allclose(exact.headings(t), plan.headings(t), atol=1e-6)
    filtered = read_csv(tmp_path / "r.csv", end_hold=0.0).plan()  # 6 Hz: the slow walk passes
    np.testing.assert_allclose(filtered.positions(t), plan.positions(t), atol=2e-4)


def _bvh(frames: list[tuple[float, ...]], frame_time=0.02, channels="Xposition Yposition Zposition "
         "Zrotation Xrotation Yrotation") -> str:
    head = ("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 " + channels + "\n"
            "  JOINT Spine\n  {\n    OFFSET 0 10 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
            "    End Site\n    {\n      OFFSET 0 10 0\n    }\n  }\n}\n")
    lines = [" ".join(f"{v:g}" for v in (*f, 0, 0, 0)) for f in frames]
    return head + f"MOTION\nFrames: {len(frames)}\nFrame Time: {frame_time}\n" + "\n".join(lines) + "\n"


def test_bvh_root_motion_becomes_the_path(tmp_path):
    # Y-up, facing +Z, centimetres: walk 40 cm along -Z (backwards), turning to face +X
    # (a yaw of +90 deg about Y, which is our +90 deg: +X is the character's left).
    n = 101
    frames = [(0.0, 95.0, -40.0 * min(1.0, max(0.0, (k - 5) / 55)), 0.0, 0.0, 90.0 * max(0.0, (k - 60) / 40))
              for k in range(n)]
    f = tmp_path / "walk.bvh"
    f.write_text(_bvh(frames))
    cfg = read_bvh(f, end_hold=0.0, lowpass=None)
    plan = cfg.plan()
    end = plan.positions(np.array([2.0]))[0]
    np.testing.assert_allclose(end, [-0.4, 0.0, 0.0], atol=1e-9)
    assert plan.headings(np.array([2.0]))[0] == pytest.approx(math.pi / 2, abs=1e-9)
    assert cfg.time[1] == pytest.approx(0.02)


@pytest.mark.parametrize(("mutate", "match"), [
    (lambda s: s.replace("HIERARCHY", "HIERARCHIE"), "not a BVH file"),
    (lambda s: s.replace("Frames: 5", "Frames: 6"), "Frames says 6 but the file has 5"),
    (lambda s: s.replace("Frame Time: 0.02", "Frame Time: 0"), "Frame Time must be a positive"),
    (lambda s: s.replace("Xposition Yposition Zposition ", "").replace("CHANNELS 6", "CHANNELS 3"),
     "no position channels"),
    (lambda s: s.split("MOTION")[0], "no root CHANNELS or no MOTION"),
    (lambda s: "", "empty file"),
])
def test_broken_bvh_files_are_refused(tmp_path, mutate, match):
    f = tmp_path / "bad.bvh"
    f.write_text(mutate(_bvh([(0.0, 95.0, -k, 0.0, 0.0, 0.0) for k in range(5)])))
    with pytest.raises(RecordingError, match=match):
        read_bvh(f)


# ----------------------------------------------------------------------------------- sway
def test_sway_figures_follow_the_literature():
    vertical, lateral, freq = sway_figures(1.2)
    assert 0.035 < vertical < 0.045 and 0.045 < lateral < 0.06 and 1.7 < freq < 1.8
    assert sway_figures(0.25)[:2] == pytest.approx((0.027, 0.070))  # slowest measured speed's
    assert sway_figures(0.25)[2] < sway_figures(1.2)[2]  # slower steps when walking slowly


def test_sway_bobs_and_sways_only_while_walking():
    path = SampledPath(PathConfig().plan(), DT, walk_sway(SwayConfig()))
    plain = PathConfig().plan()
    # the paper's labels and sub-movements kept (down and up form down-up)
    probe = np.arange(0.0, plain.duration, 0.05)
    np.testing.assert_array_equal(path.labels(probe), plain.labels(probe))
    np.testing.assert_array_equal(path.sub_movements(probe), plain.sub_movements(probe))
    assert path.sub_movement(24.0) == "down-up" and path.label_names == plain.label_names
    t = np.arange(0.0, path.duration, DT)
    dz = path.positions(t)[:, 2] - plain.positions(t)[:, 2]
    dy = path.positions(t)[:, 1] - plain.positions(t)[:, 1]
    back = (t > 2.0) & (t < 9.0)  # backwards walking: the figures at the slowest measured speed
    assert 0.8 * 0.027 < np.ptp(dz[back]) <= 0.027 + 1e-9 and 0.8 * 0.07 < np.ptp(dy[back]) <= 0.07 + 1e-9
    still = (t < 1.0) | ((t > 1.0 + 9.0) & (t < 11.0))  # start delay and the first pause
    assert np.max(np.abs(dz[still])) < 1e-9 and np.max(np.abs(dy[still])) < 1e-9
    dv = path.velocities(t) - plain.velocities(t)
    np.testing.assert_allclose(dv[:, 2], np.gradient(dz, t), atol=1e-6)
    with pytest.raises(ConfigError, match="SwayConfig.vertical must be a finite number >= 0"):
        SwayConfig(vertical=-0.01)


@pytest.mark.parametrize("arc", [1e-6, 1e-15, 1e-300, -1e-300])
def test_a_near_zero_arc_is_the_chord(arc):
    # a tiny arc angle means a huge radius: the positions must still end at the waypoint and
    # stay within the arc's sagitta of the chord (no cancellation through a far centre)
    cfg = WaypointPathConfig(waypoints=(Waypoint(t=0.0), Waypoint(t=4.0, x=-1.0, y=-0.5, arc=arc)))
    plan = WaypointPlan(cfg)
    t = np.linspace(0.0, 4.0, 401)
    p = plan.positions(t)
    np.testing.assert_allclose(p[-1], [-1.0, -0.5, 0.0], atol=1e-12)
    off_chord = np.abs(p[:, 1] - 0.5 * p[:, 0]) / math.hypot(1.0, 0.5)  # from the line through (-1, -0.5)
    assert off_chord.max() < 1e-6


def test_an_hour_long_path_is_refused():
    # a time typed in milliseconds would otherwise build a table of gigabytes per env
    cfg = WaypointPathConfig(waypoints=(Waypoint(t=0.0), Waypoint(t=5000.0, x=-1.0)))
    with pytest.raises(ConfigError, match="more than 600 s"):
        build_path(cfg, 0.001)
