"""The shipped URDF is read by independent parsers (yourdfpy, MuJoCo), and what they compute from
the tree agrees with the loop closures and with robossis's own reading of the file."""
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
import yourdfpy

from conftest import run_json  # tests/conftest.py

ACTUATED = ["arm1_swing", "arm1_extend", "arm2_swing", "arm2_extend", "arm3_swing", "arm3_extend"]


def closures(urdf_path):
    """The <loop_closure> elements, read by plain XML (standard parsers skip them)."""
    out = []
    for lc in ET.parse(urdf_path).getroot().findall("loop_closure"):
        p, c = lc.find("parent"), lc.find("child")
        out.append(
            dict(
                name=lc.get("name"),
                rod=p.get("link"),
                p_in_rod=np.array([float(v) for v in p.get("xyz").split()]),
                ring=c.get("link"),
                p_in_ring=np.array([float(v) for v in c.get("xyz").split()]),
            )
        )
    return out


def test_yourdfpy_reads_the_tree(urdf_path):
    robot = yourdfpy.URDF.load(str(urdf_path), build_scene_graph=True, load_meshes=False)
    assert robot.validate(), "yourdfpy's own validation failed"
    assert len(robot.robot.links) == 11
    assert len(robot.robot.joints) == 10
    # yourdfpy has a transmission parser but its robot parser does not call it: call it on each.
    root = ET.parse(urdf_path).getroot()
    parsed = [yourdfpy.URDF._parse_transmission(t) for t in root.findall("transmission")]
    transmitted = {j.name for t in parsed for j in t.joints}
    assert transmitted == set(ACTUATED)
    joint_names = {j.name for j in robot.robot.joints}
    assert transmitted <= joint_names


def test_loops_close_at_zero_configuration_in_yourdfpy(urdf_path):
    robot = yourdfpy.URDF.load(str(urdf_path), build_scene_graph=True, load_meshes=False)
    robot.update_cfg(np.zeros(len(robot.actuated_joint_names)))
    lcs = closures(urdf_path)
    assert len(lcs) == 3
    for lc in lcs:
        rod = robot.get_transform(lc["rod"], "fixed_ring")
        ring = robot.get_transform(lc["ring"], "fixed_ring")
        tip = rod[:3, :3] @ lc["p_in_rod"] + rod[:3, 3]
        socket = ring[:3, :3] @ lc["p_in_ring"] + ring[:3, 3]
        assert np.linalg.norm(tip - socket) < 1e-9, lc["name"]


def test_mujoco_imports_the_urdf(urdf_path):
    model = mujoco.MjModel.from_xml_path(str(urdf_path))
    names = [model.joint(i).name for i in range(model.njnt)]
    types = {model.joint(i).name: int(model.jnt_type[i]) for i in range(model.njnt)}
    assert set(ACTUATED) <= set(names)
    assert types["moving_ring_float"] == mujoco.mjtJoint.mjJNT_FREE
    for arm in (1, 2, 3):
        assert types[f"arm{arm}_swing"] == mujoco.mjtJoint.mjJNT_HINGE
        assert types[f"arm{arm}_tilt"] == mujoco.mjtJoint.mjJNT_HINGE
        assert types[f"arm{arm}_extend"] == mujoco.mjtJoint.mjJNT_SLIDE
    # Masses as in the file.
    mass = {model.body(i).name: model.body_mass[i] for i in range(model.nbody)}
    assert mass["moving_ring"] == pytest.approx(2.5)
    assert mass["arm2_cylinder"] == pytest.approx(0.8)
    # Loops closed at qpos0 in MuJoCo's own forward kinematics.
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    for lc in closures(urdf_path):
        rod, ring = model.body(lc["rod"]).id, model.body(lc["ring"]).id
        tip = data.xmat[rod].reshape(3, 3) @ lc["p_in_rod"] + data.xpos[rod]
        socket = data.xmat[ring].reshape(3, 3) @ lc["p_in_ring"] + data.xpos[ring]
        assert np.linalg.norm(tip - socket) < 1e-9, lc["name"]


def test_robossis_reads_the_same_geometry(urdf_path, robossis_bin):
    report = run_json(robossis_bin, "robot", "info", "--urdf", str(urdf_path), "--json")
    robot = yourdfpy.URDF.load(str(urdf_path), build_scene_graph=True, load_meshes=False)
    robot.update_cfg(np.zeros(len(robot.actuated_joint_names)))
    for arm_report, k in zip(report["arms"], (1, 2, 3)):
        cardan = robot.get_transform(f"arm{k}_cardan", "fixed_ring")
        assert np.allclose(np.array(arm_report["universal_mm"]) / 1e3, cardan[:3, 3], atol=1e-12)
    ratings = {a["joint"]: a["rating"] for a in report["actuators"]}
    for joint in robot.robot.joints:
        if joint.name in ratings:
            assert ratings[joint.name] == pytest.approx(joint.limit.effort)
    assert report["inverse_condition_at_home"] > 0.1


def world_inertias(model):
    """Each body's mass, centre of mass (world, m) and inertia about it (world axes, kg m^2) at
    qpos0, as MuJoCo's compiler made them."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    out = {}
    for i in range(model.nbody):
        rot = data.ximat[i].reshape(3, 3)
        out[model.body(i).name] = (
            float(model.body_mass[i]),
            data.xipos[i].copy(),
            rot @ np.diag(model.body_inertia[i]) @ rot.T,
        )
    return out


def test_the_exported_inertias_match_mujocos_own_urdf_import(urdf_path, robossis_bin, tmp_path):
    """The twin's MJCF export against MuJoCo's own reading of the URDF: every robot link's mass,
    centre of mass and inertia tensor, in the world at home (the frames of the two files differ;
    the world quantities must not)."""
    import subprocess

    subprocess.run([str(robossis_bin), "export", "mjcf", "--out", str(tmp_path / "m.xml")], check=True, capture_output=True)
    exported = world_inertias(mujoco.MjModel.from_xml_path(str(tmp_path / "m.xml")))
    imported = world_inertias(mujoco.MjModel.from_xml_path(str(urdf_path)))
    links = [n for n in imported if n.startswith("arm") or n == "moving_ring"]
    assert len(links) == 10, links
    for name in links:
        assert name in exported, f"{name} is not in the export"
        (m_a, c_a, i_a), (m_b, c_b, i_b) = exported[name], imported[name]
        assert m_a == pytest.approx(m_b, rel=1e-12), name
        assert np.allclose(c_a, c_b, atol=1e-9), (name, c_a, c_b)
        # The swing motor's reflected inertia is MuJoCo's joint armature in the export, not body
        # inertia, so the tensors agree to rounding.
        assert np.allclose(i_a, i_b, atol=1e-9 * max(1.0, np.abs(i_b).max())), (name, i_a, i_b)
