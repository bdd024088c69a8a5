"""Drive the exported Robossis model in MuJoCo the way the twin drives its rapier world.

The model (robossis export mjcf) carries the bodies, joints, loop closures and position
actuators; its JSON sidecar carries what MJCF cannot: the servo's integral action and start
preload, the settling hold, and the muscle law. Per control step (the twin's 2 ms):

- measure the joints; integrate the servo error (integral action);
- the muscles at the current pose and velocity: for each muscle, the tension
  clamp(pre + k (L - L0) + c dL/dt, 0, max) along the origin-insertion line, applied at the
  insertion on the distal fragment (held over the step, as the twin does);
- then `substeps` MuJoCo steps, the position targets interpolated from the last setpoints to
  these; ctrl = target + integral + (kv / kp) * rate, so that the position actuator's
  kp (ctrl - q) - kv qdot is the twin's servo kp (target + integral - q) + kv (rate - qdot);
- the recorded efforts are the actuator forces' mean over the step, as the twin's are.
"""
import csv
import json
import time

import mujoco
import numpy as np


def read_csv(path):
    """Header and float rows of a CSV file."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array([[float(x) for x in r] for r in rows[1:]])


class Driver:
    def __init__(self, xml_path, sidecar_path):
        self.model = mujoco.MjModel.from_xml_path(str(xml_path))
        self.data = mujoco.MjData(self.model)
        with open(sidecar_path) as f:
            self.side = json.load(f)
        m, s = self.model, self.side
        self.names = [a["name"] for a in s["actuators"]]
        self.qadr = np.array([m.jnt_qposadr[m.joint(n).id] for n in self.names])
        self.kp = np.array([a["kp"] for a in s["actuators"]])
        self.kv = np.array([a["kv"] for a in s["actuators"]])
        self.integral = np.array(s["initial_integral"], dtype=float)
        self.ki = s["integral_rate_per_s"]
        self.dt = s["control_dt_s"]
        self.substeps = s["substeps"]
        assert abs(m.opt.timestep - self.dt / self.substeps) < 1e-15
        self.ring = m.body(s["moving_ring_body"]).id
        self.distal = m.body(s["distal_body"]).id
        self.muscles = [
            (
                m.site(mu["origin_site"]).id,
                m.site(mu["insertion_site"]).id,
                mu["rest_length_m"],
                mu["stiffness_n_per_m"],
                mu["pretension_n"],
                mu["damping_n_s_per_m"],
                mu["max_force_n"],
            )
            for mu in s["muscles"]
        ]
        self._vel = np.zeros(6)
        mujoco.mj_forward(m, self.data)
        self.muscle_total = self._apply_muscles()

    def _apply_muscles(self):
        """The muscles at the current state into qfrc_applied; returns the total tension."""
        m, d = self.model, self.data
        d.qfrc_applied[:] = 0.0
        total = 0.0
        for origin, insertion, rest, k, pre, c, top in self.muscles:
            span = d.site_xpos[origin] - d.site_xpos[insertion]
            length = np.linalg.norm(span)
            unit = span / length
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, insertion, self._vel, 0)
            rate = -unit.dot(self._vel[3:])
            tension = min(max(pre + k * (length - rest) + c * rate, 0.0), top)
            total += tension
            mujoco.mj_applyFT(
                m, d, unit * tension, np.zeros(3), d.site_xpos[insertion].copy(), self.distal, d.qfrc_applied
            )
        return total

    def step(self, previous, target, rate):
        """One control step towards `target` (from `previous`), moving at `rate`."""
        m, d = self.model, self.data
        measured = d.qpos[self.qadr]
        self.integral += self.ki * (target - measured) * self.dt
        mean = np.zeros(len(self.names))
        for j in range(1, self.substeps + 1):
            s = j / self.substeps
            d.ctrl[:] = previous + (target - previous) * s + self.integral + self.kv / self.kp * rate
            self.mj_step()
            mean += d.actuator_force
        mujoco.mj_forward(m, d)
        self.after_step()
        # The muscles at the new state, held over the next step (the twin measures them after
        # each step and applies them during the next).
        self.muscle_total = self._apply_muscles()
        return mean / self.substeps

    def mj_step(self):
        """One MuJoCo step (a subclass may time it)."""
        mujoco.mj_step(self.model, self.data)

    def after_step(self):
        """Called after each control step, before the muscles are applied (a hook)."""

    def ring_pose(self):
        return self.data.xpos[self.ring].copy(), self.data.xquat[self.ring].copy()


def simulate(xml_path, sidecar_path, trajectory_path):
    """Run the exported model along the exported trajectory.

    Returns a dict of arrays per control step (row 0 is t = 0, after the settling hold): time,
    ring position (m) and quaternion (w x y z), mean actuator efforts, muscle total; and the
    wall time of the run proper (settling excluded), s.
    """
    return drive(Driver(xml_path, sidecar_path), trajectory_path)


def drive(driver, trajectory_path, on_start=None):
    """`simulate` with a given driver; `on_start(driver)` is called after the settling hold."""
    _, traj = read_csv(trajectory_path)
    n_act = len(driver.names)
    setpoints, rates = traj[:, 1 : 1 + n_act], traj[:, 1 + n_act : 1 + 2 * n_act]
    hold = setpoints[0]
    settle_efforts = np.zeros(n_act)
    for _ in range(int(round(driver.side["settle_s"] / driver.dt))):
        settle_efforts = driver.step(hold, hold, np.zeros(n_act))
    rows = len(traj)
    out = {
        "time_s": traj[:, 0],
        "position_m": np.zeros((rows, 3)),
        "quaternion": np.zeros((rows, 4)),
        "efforts": np.zeros((rows, n_act)),
        "muscle_total_n": np.zeros(rows),
    }
    out["position_m"][0], out["quaternion"][0] = driver.ring_pose()
    out["muscle_total_n"][0] = driver.muscle_total
    out["efforts"][0] = settle_efforts
    if on_start is not None:
        on_start(driver)
    start = time.perf_counter()
    for k in range(1, rows):
        out["efforts"][k] = driver.step(setpoints[k - 1], setpoints[k], rates[k])
        out["position_m"][k], out["quaternion"][k] = driver.ring_pose()
        out["muscle_total_n"][k] = driver.muscle_total
    out["wall_s"] = time.perf_counter() - start
    return out
