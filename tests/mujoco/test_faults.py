"""The twin against MuJoCo through a stall and a category 0 stop (issue 30).

`scenarios/faults/stall_category_0.toml`: arm 2's extend screw seizes during the distraction,
the monitor trips on its tracking error, and the category 0 stop cuts the power, every other
drive held by its brake, whose friction rises from the cut to the drive's rating over the
engagement time and slips above it. The twin runs it (`robossis run --csv`, both formulations of
the arms); MuJoCo runs the exported model along the same setpoints, with the same events at the
same times, read from the twin's report:

- the stall as the exported `<equality><joint>` lock of that joint, turned on at the first
  control step the fault is active in, at the joint's value at that step's start (the twin's
  jam holds from there); its actuator switched off, and the lock's constraint force read as the
  drive's effort;
- from the step after the trip, each other drive a brake: the position actuator at the twin's
  lock gains (`lock_stiffness_scale`, `lock_damping_scale` times the servo's), its target where
  the joint was when the brake engaged, its force range the holding effort of that step
  (`brake_holding_ratio` times the rating, rising linearly over `brake_engage_s`), re-anchored
  where the joint has got to after a step at that limit (it slips, as the twin's brake does).

Held to the fault-free cross-check's limits (test_mujoco.py), RMS and max, step by step over the
whole run but the brakes' engagement; over that, each drive's impulse (see the test).
"""
import json
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import driver  # noqa: E402
from test_mujoco import EFFORT_SHARE, compare  # noqa: E402

# A drive at this share of its limit counts as at the limit (sim::twin::input::AT_LIMIT).
AT_LIMIT = 0.999
# MuJoCo steps per 2 ms control step. A brake's lock is 100 times a servo's stiffness, and
# MuJoCo's position gain is explicit: at 0.1 ms (the fault-free check's step) the extends' locks
# ring, at 20 us they are resolved.
MUJOCO_SUBSTEPS = 100


class FaultDriver(driver.Driver):
    """driver.Driver with a stall and a category 0 stop at given times."""

    def __init__(self, xml_path, sidecar_path, stalled, stall_s, trip_s):
        super().__init__(xml_path, sidecar_path)
        m, s = self.model, self.side
        self.stalled = self.names.index(stalled)
        self.lock = m.equality(f"{stalled}_lock").id
        self.stall_s, self.trip_s = stall_s, trip_s
        self.ratings = np.array([a["force_limit"] for a in s["actuators"]])
        self.actuator_ids = [m.actuator(n).id for n in self.names]
        self.t = None  # the time at the start of the next control step, once the run started
        self.jammed = False
        self.held = [None] * len(self.names)

    def start(self):
        self.t = 0.0

    def holding(self, t1):
        """Each brake's holding effort over the step ending at t1, N m or N."""
        s = self.side
        rise = np.clip((t1 - self.trip_s) / s["brake_engage_s"], 0.0, 1.0) if s["brake_engage_s"] > 0 else 1.0
        return s["brake_holding_ratio"] * self.ratings * rise

    def lock_force(self):
        """The stall lock's constraint force on its joint now (0 before it is on)."""
        d = self.data
        rows = np.flatnonzero((d.efc_type[: d.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY) & (d.efc_id[: d.nefc] == self.lock))
        return float(d.efc_force[rows].sum()) if len(rows) else 0.0

    def step(self, previous, target, rate):
        if self.t is None:
            return super().step(previous, target, rate)
        m, d, s = self.model, self.data, self.side
        t1 = round((self.t + self.dt) / self.dt) * self.dt
        self.t = t1
        q = d.qpos[self.qadr].copy()
        if t1 >= self.stall_s - 1e-12 and not self.jammed:
            self.jammed = True
            d.eq_active[self.lock] = 1
            adr = self.qadr[self.stalled]
            m.eq_data[self.lock][0] = q[self.stalled] - m.qpos0[adr]
            a = self.actuator_ids[self.stalled]
            m.actuator_gainprm[a, 0] = 0.0
            m.actuator_biasprm[a, 1:3] = 0.0
        braking = t1 > self.trip_s + 1e-12
        holding = self.holding(t1)
        if braking:
            for k, a in enumerate(self.actuator_ids):
                if k == self.stalled:
                    continue
                if self.held[k] is None:
                    self.held[k] = q[k]
                    kp = self.kp[k] * s["lock_stiffness_scale"]
                    kv = self.kv[k] * s["lock_damping_scale"]
                    m.actuator_gainprm[a, 0] = kp
                    m.actuator_biasprm[a, 1] = -kp
                    m.actuator_biasprm[a, 2] = -kv
                m.actuator_forcerange[a] = [-holding[k], holding[k]]
        measured = q
        self.integral += self.ki * (target - measured) * self.dt
        mean = np.zeros(len(self.names))
        for j in range(1, self.substeps + 1):
            frac = j / self.substeps
            d.ctrl[:] = previous + (target - previous) * frac + self.integral + self.kv / self.kp * rate
            if braking:
                for k in range(len(self.names)):
                    if self.held[k] is not None:
                        d.ctrl[k] = self.held[k]
            self.mj_step()
            force = d.actuator_force.copy()
            if self.jammed:
                force[self.stalled] = self.lock_force()
            mean += force
        mean /= self.substeps
        mujoco.mj_forward(m, d)
        if braking:
            q = d.qpos[self.qadr]
            for k in range(len(self.names)):
                if self.held[k] is not None and abs(mean[k]) >= AT_LIMIT * holding[k]:
                    self.held[k] = q[k]
        self.muscle_total = self._apply_muscles()
        return mean


@pytest.fixture(scope="module")
def exported(robossis_bin, root, tmp_path_factory):
    """The scenario's exported model and setpoints."""
    out = tmp_path_factory.mktemp("faults")
    path = root / "scenarios" / "faults" / "stall_category_0.toml"
    mjcf = ("export", "mjcf", path, "--out", out / "model.xml", "--substeps", MUJOCO_SUBSTEPS)
    for args in (mjcf, ("export", "trajectory", path, "--out", out / "trajectory.csv")):
        done = subprocess.run([str(robossis_bin), *map(str, args)], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
    return path, out


def disagreements(arms, exported, robossis_bin, tmp_path):
    """The rows of the comparison of one formulation's twin with MuJoCo, and its failures."""
    path, out = exported
    scenario = tmp_path / f"stall_category_0_{arms}.toml"
    scenario.write_text(path.read_text() + f'\n[simulation]\narms = "{arms}"\n')
    done = subprocess.run(
        [str(robossis_bin), "run", str(scenario), "--quiet", "--csv", str(tmp_path / "twin.csv"), "--report", str(tmp_path / "r.json"), "--rrd", str(tmp_path / "r.rrd")],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 1, done.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["scenario"]["safety"]["stop_category"] == "category_0"
    (fault,) = report["faults"]
    trip_s = report["safety"]["events"][0]["time_s"]
    # MuJoCo along the same setpoints, as far as the twin ran (1 s past its stop).
    header, twin = driver.read_csv(tmp_path / "twin.csv")
    lines = (out / "trajectory.csv").read_text().splitlines()
    (tmp_path / "trajectory.csv").write_text("\n".join(lines[: len(twin) + 1]) + "\n")
    drv = FaultDriver(out / "model.xml", out / "model.json", fault["subject"], fault["time_s"], trip_s)
    mujoco_result = driver.drive(drv, tmp_path / "trajectory.csv", FaultDriver.start)
    # The brakes' engagement: each brake's holding effort rises over it and the brake slips and
    # re-anchors from step to step, decided on a step's mean effort to 0.1 %; its lock is 100
    # times a servo's stiffness, ringing far above the control rate, and the held positions carry
    # those decisions for about another engagement time. There the step-by-step efforts are the
    # two integrators' aliases of one event, so what is compared is each drive's impulse over the
    # window (the physical quantity both resolve), within the same share of its peak effort times
    # the window; everything else, step by step, to the fault-free limits.
    # The jam's onset is the same kind of event: the stalled joint's lock engages at once, and
    # the twin takes that step at its transient substeps (80) while MuJoCo runs at 20 us; their
    # step means of arm 1's swing there part by 0.64 % of its peak (the twin converged to it,
    # 0.62 % at 20 transient substeps, 0.64 % at 160), their impulses over the window agree.
    # Its window is as long as the brakes'.
    engage_s = json.loads((out / "model.json").read_text())["brake_engage_s"]
    time = twin[:, 0]
    stall_s = fault["time_s"]
    window = ((time > trip_s + 1e-9) & (time <= trip_s + 2.0 * engage_s + 1e-9)) | (
        (time > stall_s + 1e-9) & (time <= stall_s + 2.0 * engage_s + 1e-9)
    )
    assert window.sum() >= 2, "the window covers the engagement"
    outside = {k: (v[~window] if isinstance(v, np.ndarray) and len(v) == len(time) else v) for k, v in mujoco_result.items()}
    outside["time_s"] = mujoco_result["time_s"][~window]
    (tmp_path / "twin_outside.csv").write_text(
        ",".join(header) + "\n" + "\n".join(",".join(repr(float(x)) for x in row) for row in twin[~window]) + "\n"
    )
    rows, failures = compare(tmp_path / "twin_outside.csv", outside)
    dt = time[1] - time[0]
    effort_columns = [k for k, name in enumerate(header) if "_effort_" in name]
    for j, c in enumerate(effort_columns):
        peak = np.max(np.abs(twin[:, c]))
        impulse_twin = twin[window, c].sum() * dt
        impulse_mujoco = mujoco_result["efforts"][window, j].sum() * dt
        share = abs(impulse_twin - impulse_mujoco) / (peak * window.sum() * dt)
        rows.append(f"{header[c]:<28} impulse over the engagement: twin {impulse_twin:.5f}, MuJoCo {impulse_mujoco:.5f} ({share * 100:.4f} % of peak x window)")
        if share > EFFORT_SHARE:
            failures.append(f"{header[c]}: impulse over the engagement {share * 100:.4f} % of peak x window (limit {EFFORT_SHARE * 100} %)")
    print(f"\n{arms} arms: {fault['subject']} seized at {fault['time_s']:.4f} s, the category 0 stop tripped at {trip_s:.3f} s")
    print("\n".join(rows))
    return failures


def test_the_multibody_twin_agrees_with_mujoco_through_a_stall_and_a_category_0_stop(exported, robossis_bin, tmp_path):
    failures = disagreements("multibody", exported, robossis_bin, tmp_path)
    assert not failures, "the engines disagree through the stall and the stop:\n" + "\n".join(failures)


def test_the_impulse_twin_misresolves_the_brakes_engagement_and_the_check_says_so(exported, robossis_bin, tmp_path):
    """The impulse-joint twin (20 x 2), through the same run: its swing drives chatter after the
    brakes engage (the lock, 100 times a servo's stiffness, solved as a motor constraint
    in 100 us substeps), and the jam's onset jolts arm 2's extend. Measured: arm 1's swing 70 % of
    its peak off MuJoCo at 5.746 s. The check must catch it, so its limits have teeth."""
    failures = disagreements("impulse", exported, robossis_bin, tmp_path)
    caught = {f.split(":")[0] for f in failures}
    print("caught by: " + ", ".join(sorted(caught)))
    assert any("swing_effort" in c for c in caught), "the impulse twin's brake chatter passes the check: its limits are too loose"
