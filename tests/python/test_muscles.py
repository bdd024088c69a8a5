"""The muscle model against values computed here from the OpenSim gait2392 figures
(sim/data/gait2392_thigh_muscles.csv), not from robossis's code: each spanning muscle's share of
the scenario's totals goes by its maximum isometric force, and its tension at the start pose is
clamp(pretension + k (L - L0), 0, F_max) over its origin-insertion line in MuJoCo's forward
kinematics of the exported model."""
import csv
import json
import subprocess

import mujoco
import numpy as np
import pytest

# The scenario defaults (DESIGN, scenarios/default.toml): totals over the spanning muscles.
TOTAL_STIFFNESS_N_PER_M = 8.0e3
TOTAL_PRETENSION_N = 420.0
TOTAL_DAMPING_N_S_PER_M = 200.0


def opensim_max_forces(root):
    with open(root / "sim" / "data" / "gait2392_thigh_muscles.csv", newline="") as f:
        return {r["muscle"]: float(r["max_isometric_force_n"]) for r in csv.DictReader(f)}


@pytest.fixture(scope="module")
def exported(robossis_bin, tmp_path_factory):
    out = tmp_path_factory.mktemp("muscles") / "m.xml"
    subprocess.run([str(robossis_bin), "export", "mjcf", "--out", str(out)], check=True, capture_output=True)
    return mujoco.MjModel.from_xml_path(str(out)), json.load(open(out.with_suffix(".json")))


def test_each_muscle_takes_its_opensim_share_of_the_totals(exported, root):
    _, side = exported
    forces = opensim_max_forces(root)
    muscles = side["muscles"]
    assert len(muscles) == 11, [m["name"] for m in muscles]
    total = sum(forces[m["name"]] for m in muscles)
    for m in muscles:
        share = forces[m["name"]] / total
        assert m["max_force_n"] == forces[m["name"]], m["name"]
        assert m["stiffness_n_per_m"] == pytest.approx(TOTAL_STIFFNESS_N_PER_M * share, rel=1e-12)
        assert m["pretension_n"] == pytest.approx(TOTAL_PRETENSION_N * share, rel=1e-12)
        assert m["damping_n_s_per_m"] == pytest.approx(TOTAL_DAMPING_N_S_PER_M * share, rel=1e-12)


def start_tensions(model, side):
    """Each muscle's tension at the exported start pose, from MuJoCo's site positions."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    out = []
    for m in side["muscles"]:
        length = np.linalg.norm(data.site_xpos[model.site(m["origin_site"]).id] - data.site_xpos[model.site(m["insertion_site"]).id])
        t = m["pretension_n"] + m["stiffness_n_per_m"] * (length - m["rest_length_m"])
        out.append(min(max(t, 0.0), m["max_force_n"]))
    return np.array(out)


def test_the_start_pull_is_the_law_over_the_exported_geometry(exported, robossis_bin, root, tmp_path):
    """The twin's muscle total at t = 0 (its CSV) against the law evaluated here."""
    model, side = exported
    expected = start_tensions(model, side).sum()
    done = subprocess.run(
        [str(robossis_bin), "run", "--quiet", "--csv", str(tmp_path / "t.csv"), "--report", str(tmp_path / "r.json"), "--rrd", str(tmp_path / "r.rrd")],
        capture_output=True,
        text=True,
    )
    assert done.returncode in (0, 1), done.stderr
    with open(tmp_path / "t.csv", newline="") as f:
        rows = list(csv.reader(f))
    twin = float(rows[1][rows[0].index("muscle_total_n")])
    print(f"\nstart pull: {expected:.2f} N by the law here, {twin:.2f} N in the twin")
    # The twin starts after settling: the ring sits within its servo error (micrometres) of the
    # start pose, some 0.01 N of pull at 8 N/mm.
    assert twin == pytest.approx(expected, abs=0.5)
