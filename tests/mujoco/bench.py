"""MuJoCo's speed at the twin's accuracy, against the twin's speed measured just before (issue 16).

    .venv/bin/python tests/mujoco/bench.py             # the twin bench, then the MuJoCo step search
    .venv/bin/python tests/mujoco/bench.py --twin-json target/twin_speed/twin_speed.json
    .venv/bin/python tests/mujoco/bench.py --agreement target/twin_speed   # (the twin bench calls this)

1. The twin: `cargo bench -p sim --bench twin_speed` on the default scenario (its real-time factor
   on one core, hold error, closure gap; it writes the exported model, the setpoints and its own
   series to target/twin_speed/).
2. MuJoCo, on that exported model and those setpoints, driven as driver.py drives it (the muscles
   per 2 ms control step, the servo targets interpolated per step): first at the twin's own
   substep, the reference; then at larger steps. A step meets the twin's accuracy when, against
   the reference, it stays within the cross-check's limits (test_mujoco.py: ring 0.1 mm and
   0.015 deg, each effort 0.25 % of its peak, muscles 0.05 %) and its ball closures within
   0.01 mm (the twin's closure target). The equality constraints' time constant follows the step
   (solref = 2 steps, as the export sets it).
3. The ratios: each twin formulation's real-time factor over MuJoCo's at its largest step that meets the
   accuracy, MuJoCo timed inside mj_step only (the engine alone; Python's per-step muscle work
   left out, which favours MuJoCo) and as driven (all of it).
"""
import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import driver  # noqa: E402
from test_mujoco import ANGLE_DEG, EFFORT_SHARE, MUSCLE_SHARE, POSITION_MM, compare  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
CLOSURE_MM = 0.01
# Candidate MuJoCo steps, ms: the divisors of the 2 ms control step from the twin's substep up.
CANDIDATES_MS = [0.1, 0.2, 0.25, 0.4, 0.5, 1.0, 2.0]


class Timed(driver.Driver):
    """driver.Driver at another MuJoCo step, timing mj_step alone and tracking the closures."""

    def __init__(self, xml_path, sidecar_path, step_s=None):
        super().__init__(xml_path, sidecar_path)
        if step_s is not None:
            m = self.model
            self.substeps = int(round(self.dt / step_s))
            m.opt.timestep = self.dt / self.substeps
            m.eq_solref[:, 0] = 2.0 * m.opt.timestep
            mujoco.mj_forward(m, self.data)
        self.engine_s = 0.0
        self.worst_closure_m = 0.0
        self.timing = False

    def mj_step(self):
        start = time.perf_counter()
        mujoco.mj_step(self.model, self.data)
        if self.timing:
            self.engine_s += time.perf_counter() - start

    def after_step(self):
        self.worst_closure_m = max(self.worst_closure_m, self.closure_m())

    def closure_m(self):
        """The widest ball-closure gap now, m: the equality rows' violation per constraint."""
        d = self.data
        worst = 0.0
        rows = np.flatnonzero(d.efc_type[: d.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        for eq in np.unique(d.efc_id[rows]):
            gap = d.efc_pos[rows[d.efc_id[rows] == eq]]
            worst = max(worst, float(np.linalg.norm(gap)))
        return worst


def run(directory, step_s=None):
    """MuJoCo along the exported setpoints; the series (as driver.simulate) and its timings."""
    drv = Timed(directory / "model.xml", directory / "model.json", step_s)

    def start_timing(d):
        d.timing, d.worst_closure_m = True, 0.0

    out = driver.drive(drv, directory / "trajectory.csv", start_timing)
    out["engine_s"] = drv.engine_s
    out["closure_m"] = drv.worst_closure_m
    out["finite"] = bool(np.all(np.isfinite(out["position_m"])) and np.all(np.isfinite(out["efforts"])))
    out["duration_s"] = float(out["time_s"][-1] - out["time_s"][0])
    out["step_s"] = drv.model.opt.timestep
    return out


def write_series(path, header, result):
    """MuJoCo's series in the twin's CSV layout (the columns compare() reads)."""
    col = {name: k for k, name in enumerate(header)}
    rows = np.zeros((len(result["time_s"]), len(header)))
    rows[:, col["time_s"]] = result["time_s"]
    rows[:, col["ring_x_m"] : col["ring_z_m"] + 1] = result["position_m"]
    rows[:, col["ring_qw"] : col["ring_qz"] + 1] = result["quaternion"]
    for k, name in enumerate(h for h in header if "_effort_" in h):
        rows[:, col[name]] = result["efforts"][:, k]
    rows[:, col["muscle_total_n"]] = result["muscle_total_n"]
    with open(path, "w") as f:
        f.write(",".join(header) + "\n")
        for r in rows:
            f.write(",".join(repr(float(x)) for x in r) + "\n")


def twins(directory):
    """The twin bench's figures, one entry per formulation of the arms (twin_speed.json)."""
    with open(directory / "twin_speed.json") as f:
        return json.load(f)["twins"]


def agreement(directory):
    """Each formulation's series against MuJoCo at the export's step (the cross-check's comparison)."""
    reference = run(directory)
    for twin in twins(directory):
        rows, failures = compare(directory / twin["series"], reference)
        print(
            f"MuJoCo {mujoco.__version__} agreement, {twin['arms']} arms, MuJoCo at {reference['step_s'] * 1e3:g} ms "
            "(the export's step):"
        )
        print("\n".join("  " + r for r in rows))
        print("  within the cross-check's limits" if not failures else "  beyond the limits:\n  " + "\n  ".join(failures))
    return reference


def search(directory):
    """The step search and the ratios."""
    header, _ = driver.read_csv(directory / twins(directory)[0]["series"])
    reference = agreement(directory)
    write_series(directory / "mujoco_reference.csv", header, reference)
    print(
        f"\nMuJoCo step search (against its own run at {reference['step_s'] * 1e3:g} ms; limits: ring {POSITION_MM} mm, "
        f"{ANGLE_DEG} deg, efforts {EFFORT_SHARE * 100:g} % of peak, muscles {MUSCLE_SHARE * 100:g} %, closures {CLOSURE_MM} mm)"
    )
    print("| step (ms) | engine real-time factor | driven real-time factor | worst closure (mm) | meets the accuracy | worst item |")
    print("|---:|---:|---:|---:|---|---|")
    best = None
    for ms in CANDIDATES_MS:
        result = reference if abs(ms * 1e-3 - reference["step_s"]) < 1e-12 else run(directory, ms * 1e-3)
        engine = result["duration_s"] / result["engine_s"]
        driven = result["duration_s"] / result["wall_s"]
        if result["finite"]:
            write_series(directory / "mujoco_candidate.csv", header, result)
            _, failures = compare(directory / "mujoco_candidate.csv", reference)
            if result["closure_m"] * 1e3 > CLOSURE_MM:
                failures.append(f"closure {result['closure_m'] * 1e3:.4f} mm")
        else:
            failures = ["diverged"]
        ok = not failures
        print(
            f"| {ms:g} | {engine:.1f} | {driven:.1f} | {result['closure_m'] * 1e3:.5f} | {'yes' if ok else 'no'} | "
            f"{failures[0] if failures else ''} |"
        )
        if ok:
            best = (ms, engine, driven)
    if best is None:
        print("MuJoCo met the accuracy at no step tried")
    else:
        ms, engine, driven = best
        print(f"\nMuJoCo: largest step that meets the accuracy {ms:g} ms: {engine:.1f}x real time (engine), {driven:.1f}x (Python-driven)")
    for twin in twins(directory):
        factor = twin["real_time_factor"]
        print(
            f"the twin, {twin['arms']} arms: {factor:.2f}x real time on one core ({twin['dt_s'] * 1e3:g} ms x {twin['substeps']} substeps, "
            f"{twin['pgs_iterations']} passes); hold error {twin['hold_error_of_kind'] * 100:.4f} % of the largest effort "
            f"of each kind, closure {twin['closure_gap_m'] * 1e3:.5f} mm"
        )
        if best is not None:
            print(f"  ratio twin / MuJoCo: {factor / engine:.3f} against the engine alone, {factor / driven:.3f} against the driven run")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agreement", type=Path, help="only the twin's agreement with MuJoCo, for the files in this directory")
    parser.add_argument("--twin-json", type=Path, help="the twin's figures (twin_speed.json) instead of running the twin bench")
    args = parser.parse_args()
    if args.agreement:
        agreement(args.agreement)
        return
    directory = ROOT / "target" / "twin_speed"
    if args.twin_json is None:
        env = dict(os.environ, TWIN_SPEED_MUJOCO="0")
        subprocess.run(["cargo", "bench", "-p", "sim", "--bench", "twin_speed"], cwd=ROOT, env=env, check=True)
    else:
        directory = args.twin_json.parent
    search(directory)


if __name__ == "__main__":
    main()
