"""A recording of the default scenario, read back with the rerun SDK of the same version: the
3D scene, the cameras and X-rays, and every time series are there, with the expected counts."""
import json
import re
import subprocess

import pytest
import rerun.experimental as rx


@pytest.fixture(scope="module")
def recording(tmp_path_factory, robossis_bin):
    out = tmp_path_factory.mktemp("run")
    rrd, report = out / "default.rrd", out / "default.json"
    # The default ends beyond its alignment tolerance today (exit 1); its files are complete.
    done = subprocess.run(
        [str(robossis_bin), "run", "--quiet", "--rrd", str(rrd), "--report", str(report)],
        capture_output=True,
    )
    assert done.returncode in (0, 1), done.stderr
    reader = rx.RrdReader(str(rrd))
    blueprints = list(reader.blueprints())
    assert len(blueprints) == 1, "the default layout travels with the recording"
    return reader.store(), json.loads(report.read_text()), reader.store(store=blueprints[0])


def rows(summary):
    """Entity path -> (rows, static) from the store's summary (one line per chunk, summed)."""
    out = {}
    for line in summary.splitlines():
        m = re.match(r"(\S+) rows=(\d+) static=(True|False)", line)
        if m:
            n, static = out.get(m.group(1), (0, True))
            out[m.group(1)] = (n + int(m.group(2)), static and m.group(3) == "True")
    return out


def test_scene_cameras_and_series_are_recorded(recording):
    store, report, _ = recording
    paths = set(store.schema().entity_paths())
    expected = {
        "/world/robot/fixed_ring", "/world/robot/moving_ring",
        "/world/bones/proximal", "/world/bones/distal", "/world/muscles",
        "/world/carm/view1", "/world/carm/view2", "/world/carm/view1/xray", "/world/carm/view2/xray",
        "/xray/view1", "/xray/view2", "/plan/step",
        "/plots/muscles/total", "/plots/loop_residual_mm",
        "/plots/alignment/translation_mm", "/plots/alignment/angulation_deg",
        "/plots/alignment/rotation_deg", "/plots/alignment/length_mm",
    }
    for arm in (1, 2, 3):
        expected |= {f"/plots/actuators/arm{arm}_swing", f"/plots/actuators/arm{arm}_extend"}
        expected |= {f"/plots/reaction_components/arm{arm}_ball_n"}
        expected |= {f"/world/robot/arm{arm}_{link}" for link in ("cardan", "cylinder", "rod")}
    expected |= {"/world/robot/ball_forces", "/world/bones/proximal/pins", "/world/bones/distal/pins"}
    assert expected <= paths, sorted(expected - paths)
    muscles = [p for p in paths if p.startswith("/plots/muscles/") and p != "/plots/muscles/total"]
    # The gait2392 muscles spanning the default fracture at their sites on the femur mesh: the
    # ten of the straight-shaft mapping and the vastus medialis, whose origin lies above the
    # band there.
    assert len(muscles) == 11, sorted(muscles)


def test_counts_match_the_run(recording):
    store, report, _ = recording
    counts = rows(store.summary())
    duration = report["steps"][-1]["end_s"]
    # Every tenth 2 ms step (20 ms), from t = 0 to the end of the hold.
    expected = int(round(duration / 0.02)) + 1
    # The distal bone's mesh is logged once; its transform at every recorded state.
    for path in ("/plots/actuators/arm1_extend", "/plots/muscles/total", "/plots/alignment/translation_mm"):
        n, static = counts[path]
        assert not static and abs(n - expected) <= 2, (path, n, expected)
    assert counts["/plan/step"][0] == 5
    for path in ("/world/carm/view1/xray", "/xray/view2", "/world/bones/proximal"):
        assert counts[path][1], f"{path} should be static"
    n, _ = counts["/world/bones/distal"]
    assert abs(n - (expected + 1)) <= 2, ("/world/bones/distal", n, expected)


def blueprint_columns(blueprint, column):
    """Entity path -> the values of one column, over the blueprint's chunks that have it."""
    out = {}
    for chunk in blueprint.stream():
        batch = chunk.to_record_batch()
        for i, field in enumerate(batch.schema):
            if field.name == column:
                out[chunk.entity_path] = batch.column(i).to_pylist()
    return out


def test_the_effort_plots_are_scaled_to_the_efforts_not_to_the_limits(recording):
    """Regression (issue 31): the extend-force plot spanned the monitor's +-limits, about
    1,400 N, and the drives' 200-280 N showed as flat lines. Each effort view's Y range is now
    the efforts' own, and the limits, still logged beside them, lie outside it."""
    store, report, blueprint = recording
    names = blueprint_columns(blueprint, "ViewBlueprint:display_name")
    ranges = blueprint_columns(blueprint, "ScalarAxis:range")
    paths = set(store.schema().entity_paths())
    for title, key in (("extend forces (N)", "peak_force_n"), ("swing torques (N m)", "peak_torque_nm")):
        view = next(path for path, value in names.items() if value == [[title]])
        assert f"{view}/ScalarAxis" in ranges, f"{title}: no Y range in the layout"
        low, high = ranges[f"{view}/ScalarAxis"][0][0]  # one row, one range
        actuators = [a for step in report["steps"] for a in step["actuators"] if key in a]
        peak = max(a[key] for a in actuators)
        rating = max(a["rating"] for a in actuators)
        # The range reaches the largest |effort| (the plot logs every tenth step, the peak is
        # over all of them) and stops well short of the limits at a large share of the rating.
        reach = max(-low, high)
        assert 0.97 * peak <= reach <= 1.25 * peak, (title, low, high, peak)
        assert -0.5 * rating < low < high < 0.5 * rating, (title, low, high, rating)
    for arm in (1, 2, 3):
        assert f"/plots/actuators/limits/arm{arm}_extend" in paths, "the limits are still drawn"


def free_port():
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_connect_streams_the_recording_to_a_listening_server(tmp_path, robossis_bin):
    """`run --connect URL` streams to a rerun gRPC server (here one that saves what it gets)."""
    import pathlib
    import socket
    import sys
    import time

    rerun_cli = pathlib.Path(sys.executable).parent / "rerun"
    port = free_port()
    got = tmp_path / "streamed.rrd"
    # The `rerun` on the PATH is a Python wrapper around the native server: start it in its own
    # process group, so that stopping the group stops the server too.
    server = subprocess.Popen(
        [str(rerun_cli), "--serve-grpc", "--port", str(port), "--save", str(got)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.time() + 30
        while time.time() < deadline:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.2)
        out = subprocess.run(
            [str(robossis_bin), "run", "--quiet", "--connect", f"rerun+http://127.0.0.1:{port}/proxy",
             "--rrd", str(tmp_path / "run.rrd"), "--report", str(tmp_path / "run.json")],
            capture_output=True, text=True,
        )
        assert out.returncode in (0, 1), out.stderr
        # Beyond the tolerance the summary comes on standard error, with exit code 1.
        assert "recording streamed to" in out.stdout + out.stderr
        time.sleep(2)
    finally:
        import os
        import signal

        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)
    # The server's stream file has no footer (it was cut by the stop): read it eagerly.
    store = rx.RrdReader(str(got)).stream().collect()
    paths = set(store.schema().entity_paths())
    assert {"/world/robot/moving_ring", "/xray/view1", "/plots/muscles/total"} <= paths
