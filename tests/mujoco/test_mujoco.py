"""The twin against MuJoCo on the same model, trajectory and muscle law.

`robossis export mjcf` and `robossis export trajectory` give MuJoCo the twin's own model and
setpoints; `robossis run --csv` gives the twin's time series. driver.py runs MuJoCo the way the
twin runs rapier. Compared at every 2 ms control step: the moving ring's pose (RMS and max, mm
and degrees), each actuator's effort (RMS error as a share of its peak), the muscle total.
Limits, RMS and max alike, at about twice the worst agreement measured on the two shipped
scenarios (MuJoCo 4.0.1): ring position 0.1 mm (measured 0.052), orientation 0.015 deg (0.0081),
each actuator's effort 0.25 % of its peak (0.127), the muscle total 0.05 % (0.027). That is tight
enough that the one-pass solver fault (one Gauss-Seidel pass per substep) fails them in
position (0.110 mm), orientation (0.0173 deg) and the arm 2 extend effort (0.29 %):
`test_the_one_pass_solver_fault_fails_the_check` shows it on every run.
"""
import json
import subprocess
import sys

import numpy as np
import pytest

sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
import driver  # noqa: E402

POSITION_MM = 0.1
ANGLE_DEG = 0.015
EFFORT_SHARE = 0.0025
MUSCLE_SHARE = 0.0005


def quaternion_angle_deg(a, b):
    """Angle between two rotations given as unit quaternions (rows, w x y z), degrees."""
    dot = np.clip(np.abs(np.sum(a * b, axis=1)), 0.0, 1.0)
    return 2.0 * np.degrees(np.arccos(dot))


def compare(twin_csv, mujoco):
    """Each series' agreement; and the failures, each saying which series, how far, and when."""
    header, twin = driver.read_csv(twin_csv)
    col = {name: k for k, name in enumerate(header)}
    assert len(twin) == len(mujoco["time_s"]), "the twin and the trajectory have the same steps"
    time = twin[:, col["time_s"]]
    assert np.allclose(time, mujoco["time_s"], atol=1e-9)
    rows, failures = [], []

    def check(name, error, limit, unit):
        rms = float(np.sqrt(np.mean(error**2)))
        worst = int(np.argmax(np.abs(error)))
        rows.append(f"{name:<28} rms {rms:10.5f} {unit:<8} max {abs(error[worst]):10.5f} at t = {time[worst]:6.2f} s")
        if rms > limit or abs(error[worst]) > limit:
            failures.append(f"{name}: rms {rms:.5f}, max {abs(error[worst]):.5f} {unit} at t = {time[worst]:.3f} s (limit {limit} {unit})")

    position = np.linalg.norm(mujoco["position_m"] - twin[:, col["ring_x_m"] : col["ring_z_m"] + 1], axis=1)
    check("ring position", position * 1e3, POSITION_MM, "mm")
    angle = quaternion_angle_deg(mujoco["quaternion"], twin[:, col["ring_qw"] : col["ring_qz"] + 1])
    check("ring orientation", angle, ANGLE_DEG, "deg")
    effort_columns = [h for h in header if "_effort_" in h]
    for k, name in enumerate(effort_columns):
        series = twin[:, col[name]]
        peak = np.max(np.abs(series))
        share = (mujoco["efforts"][:, k] - series) / peak
        check(f"{name} / peak", share * 100.0, EFFORT_SHARE * 100.0, "% peak")
    muscles = twin[:, col["muscle_total_n"]]
    check("muscle total / peak", (mujoco["muscle_total_n"] - muscles) / muscles.max() * 100.0, MUSCLE_SHARE * 100.0, "% peak")
    return rows, failures


def twin_run(robossis_bin, path, out):
    """The twin's CSV and report for a scenario. A run beyond its alignment tolerance exits 1
    with every file written (the default, on the gait2392 femur, does today); the physics is
    compared either way."""
    done = subprocess.run([str(robossis_bin), "run", str(path), "--quiet", "--csv", str(out / "twin.csv"), "--report", str(out / "report.json"), "--rrd", str(out / "run.rrd")], capture_output=True, text=True)
    assert done.returncode in (0, 1), done.stderr
    return out / "twin.csv"


_MUJOCO = {}


def mujoco_run(robossis_bin, path, out):
    """MuJoCo on the exported model and trajectory of a scenario (once per scenario)."""
    if path not in _MUJOCO:
        run = lambda *args: subprocess.run([str(robossis_bin), *map(str, args)], check=True, capture_output=True, text=True)  # noqa: E731
        run("export", "mjcf", path, "--out", out / "model.xml")
        run("export", "trajectory", path, "--out", out / "trajectory.csv")
        _MUJOCO[path] = (driver.simulate(out / "model.xml", out / "model.json", out / "trajectory.csv"), out / "model.json")
    return _MUJOCO[path]


@pytest.mark.parametrize("arms", ["impulse", "multibody"])
@pytest.mark.parametrize("scenario", ["default", "high_tone"])
def test_the_twin_agrees_with_mujoco(scenario, arms, robossis_bin, root, tmp_path):
    """Both formulations of the twin's arms against the same MuJoCo run (MuJoCo at the export's
    0.1 ms step; the twin at its own defaults: impulse 20 substeps, multibody 2)."""
    path = root / "scenarios" / f"{scenario}.toml"
    twin_scenario = tmp_path / f"{scenario}_{arms}.toml"
    twin_scenario.write_text(path.read_text() + f'\n[simulation]\narms = "{arms}"\n')
    twin_run(robossis_bin, twin_scenario, tmp_path)
    mujoco, sidecar = mujoco_run(robossis_bin, path, tmp_path)
    rows, failures = compare(tmp_path / "twin.csv", mujoco)
    # Speed on the same trajectory, in control steps per second of wall time: the twin's
    # simulation stage (its settling hold included) against the MuJoCo run (settling excluded;
    # the Python driver's own per-step work included).
    with open(tmp_path / "report.json") as f:
        report = json.load(f)
    side = json.load(open(sidecar))
    steps = len(mujoco["time_s"]) - 1
    settle = round(side["settle_s"] / side["control_dt_s"])
    twin_rate = (steps + settle) / report["timings_s"]["simulation"]
    mujoco_rate = steps / mujoco["wall_s"]
    print(f"\n{scenario}, {arms} arms: twin against MuJoCo {__import__('mujoco').__version__}, {steps} steps of {side['control_dt_s'] * 1e3:g} ms")
    print("\n".join(rows))
    print(f"speed: twin {twin_rate:.0f} steps/s, MuJoCo (Python-driven) {mujoco_rate:.0f} steps/s, ratio twin/MuJoCo {twin_rate / mujoco_rate:.2f}")
    assert not failures, "the engines disagree:\n" + "\n".join(failures)


def test_the_one_pass_solver_fault_fails_the_check(robossis_bin, root, tmp_path):
    """The fault the cross-check once found, put back: one Gauss-Seidel pass per substep
    (`simulation.pgs_iterations = 1`) of the impulse-joint twin under high tone. The same MuJoCo run must then disagree,
    so the limits above would have caught it."""
    path = root / "scenarios" / "high_tone.toml"
    faulty = tmp_path / "one_pass.toml"
    faulty.write_text(path.read_text() + '\n[simulation]\narms = "impulse"\npgs_iterations = 1\n')
    twin_run(robossis_bin, faulty, tmp_path)
    mujoco, _ = mujoco_run(robossis_bin, path, tmp_path)
    rows, failures = compare(tmp_path / "twin.csv", mujoco)
    print("\nhigh tone with one Gauss-Seidel pass:\n" + "\n".join(rows))
    caught = {f.split(":")[0] for f in failures}
    print("caught by: " + ", ".join(sorted(caught)))
    assert {"ring position", "ring orientation"} <= caught, "the one-pass fault passes the pose check: its limits are too loose"
    assert any("effort" in c for c in caught), "the one-pass fault passes the effort check: its limits are too loose"


def test_the_export_carries_the_twin_model(robossis_bin, root, tmp_path):
    """The exported model has the URDF's masses, the twin's gains and limits, and closed loops."""
    import mujoco

    subprocess.run([str(robossis_bin), "export", "mjcf", "--out", str(tmp_path / "m.xml")], check=True)
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "m.xml"))
    side = json.load(open(tmp_path / "m.json"))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert m.neq == 3 + 6 and m.nu == 6, "three ball closures and a lock per actuated joint"
    assert not any(d.eq_active[3:]), "the locks are off until a driver seizes a joint"
    assert d.nefc == 9 and np.max(np.abs(d.efc_pos[:9])) < 1e-9, "the three ball closures are closed at home"
    urdf = subprocess.run([str(robossis_bin), "robot", "info", "--json"], check=True, capture_output=True, text=True)
    info = json.loads(urdf.stdout)
    moving = sum(m.body_mass[m.body(n).id] for n in [m.body(i).name for i in range(m.nbody)] if n.startswith("arm"))
    moving += m.body_mass[m.body("moving_ring").id]
    assert abs(moving - info["moving_mass_kg"]) < 1e-9
    for k, a in enumerate(side["actuators"]):
        act = m.actuator(a["name"])
        assert act.gainprm[0] == a["kp"] and act.biasprm[2] == -a["kv"]
        assert act.forcerange[1] == a["force_limit"]
    swing = m.joint("arm1_swing")
    assert swing.armature[0] == pytest.approx(0.02)
