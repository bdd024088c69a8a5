"""The speed benchmark's MuJoCo side (bench.py): its driver really runs at the step it is given,
keeps the equality time constant at two steps, measures the closures, and its series compares
like the twin's."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import bench  # noqa: E402


@pytest.fixture(scope="module")
def exported(robossis_bin, tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    subprocess.run([str(robossis_bin), "export", "mjcf", "--out", str(out / "model.xml")], check=True, capture_output=True)
    return out


def test_the_driver_runs_at_the_step_it_is_given(exported):
    timed = bench.Timed(exported / "model.xml", exported / "model.json", 0.5e-3)
    assert timed.substeps == round(timed.dt / 0.5e-3)
    assert timed.model.opt.timestep == pytest.approx(0.5e-3, abs=1e-15)
    assert np.allclose(timed.model.eq_solref[:, 0], 1e-3)
    own = bench.Timed(exported / "model.xml", exported / "model.json")
    assert own.model.opt.timestep == pytest.approx(own.dt / own.substeps, abs=1e-15)


def test_the_closures_are_measured(exported):
    """Closed at home (the export's assertion), and the gap seen when a closure is pulled open."""
    import mujoco

    timed = bench.Timed(exported / "model.xml", exported / "model.json")
    assert timed.closure_m() < 1e-9
    m, d = timed.model, timed.data
    rod = [m.joint(k).id for k in range(m.njnt) if m.joint(k).name.endswith("_extend")][0]
    d.qpos[m.jnt_qposadr[rod]] += 0.002
    mujoco.mj_forward(m, d)
    assert 0.001 < timed.closure_m() < 0.003, "2 mm of extension opens one closure by about that much"
