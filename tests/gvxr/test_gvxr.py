"""The project's X-ray renderer against gVirtualXray (gVXR), as MuJoCo checks the physics.

`robossis export xray-scene` writes the scene the renderer traces (the gait2392 fragment meshes
and canals, the thigh, the coin and the four steel half-pins, each as a closed STL mesh in the
marker frame, with its attenuation) and each view's rig; render.py builds the same C-arm in gVXR.
On the default scenario's two views (-45 and +45 deg, 1024 x 1024, one energy):

- line integrals: log-attenuation inside the bone and inside the coin agrees within 2 %;
- projected geometry: the coin's centre (gVXR's path-length centroid against the sidecar's truth,
  which the project's projection gives) and the bone's edges (where the log-attenuation
  first rises across each outer cortex, in both images) agree within 0.3 px;
- the whole chain: `xray locate` on gVXR's views, with the detector's Poisson noise and blur
  added as the project's renderer adds them, is as accurate as on the project's own views.
- registration's DRR: its path lengths through each fragment's CT surface agree with gVXR's
  through the same surface to 1 um (p95), and with gVXR's through the rendered mesh within the
  CT's resampling (0.42 mm p95);
- registration on gVXR's views (AP to 80 deg, pins in and out of view, an overlap in one view),
  through the whole chain (`[acquisition] source = "files"`), against the issue's targets.

Both renderers are noise-free and unblurred for the first two checks. The figures are printed
(pytest -s). gVXR renders at twice the resolution (2 x 2 rays per pixel, as the project does);
two such views with their path lengths take about a minute on two cores.
"""
import json
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

sys.path.insert(0, str(pathlib.Path(__file__).parent))
import render  # noqa: E402

# The issue's limits (issue 13): relative log-attenuation, px.
LOG_ATTENUATION_SHARE = 0.02
GEOMETRY_PX = 0.3
# Quantisation floor of a 16-bit transmission image: below this the file holds no signal.
FLOOR = 8.0 / 65535.0

FRAGMENTS = ["proximal fragment (mesh)", "distal fragment (mesh)"]


def run(binary, *args):
    subprocess.run([str(binary), *map(str, args)], check=True, capture_output=True, text=True)


def write_scenario(path, photons, blur):
    path.write_text(
        "[carm]\nview_angles_deg = [-45.0, 45.0]\n"
        f"photons_per_pixel = {photons}\nblur_px = {blur}\n"
    )
    return path


def read_transmission(path):
    return np.asarray(Image.open(path), dtype=np.float64) / 65535.0


@pytest.fixture(scope="module")
def scene(tmp_path_factory, robossis_bin):
    """The noise-free scene exported and rendered by both, with gVXR's path lengths."""
    folder = tmp_path_factory.mktemp("gvxr")
    scenario = write_scenario(folder / "plain.toml", 0.0, 0.0)
    run(robossis_bin, "export", "xray-scene", scenario, "--out", folder)
    run(robossis_bin, "xray", "render", scenario, "--out", folder)
    folder, exported = render.load_scene(folder)
    views = []
    for k in range(2):
        transmission, lengths = render.render_view(
            folder, exported, k, lengths_of=["coin", *FRAGMENTS]
        )
        views.append(
            {
                "gvxr": transmission,
                "own": read_transmission(folder / f"view{k + 1}.png"),
                "lengths": lengths,
                "sidecar": json.loads((folder / f"view{k + 1}.json").read_text()),
            }
        )
    return folder, exported, views


def erode(mask, px):
    """A mask shrunk by `px` pixels (4-neighbour steps)."""
    out = mask.copy()
    for _ in range(px):
        inner = out.copy()
        inner[1:, :] &= out[:-1, :]
        inner[:-1, :] &= out[1:, :]
        inner[:, 1:] &= out[:, :-1]
        inner[:, :-1] &= out[:, 1:]
        out = inner
    return out


def log_attenuation(t):
    return -np.log(np.clip(t, 1e-12, None))


@pytest.mark.parametrize("view", [0, 1])
def test_log_attenuation_agrees_with_gvxr_inside_the_bone_and_the_coin(scene, view):
    _, _, views = scene
    v = views[view]
    readable = v["own"] > FLOOR
    la_gvxr, la_own = log_attenuation(v["gvxr"]), log_attenuation(v["own"])
    for item, names in [("coin", ["coin"]), ("bone", FRAGMENTS)]:
        inside = np.zeros(la_own.shape, bool)
        for name in names:
            inside |= v["lengths"][name] > 0.0
        # Two pixels in from every edge: the comparison is of the line integrals, not of where
        # a pixel's four rays straddle an edge.
        mask = erode(inside, 2) & readable
        share = np.abs(la_gvxr[mask] - la_own[mask]) / la_own[mask]
        median, p95 = np.median(share), np.percentile(share, 95)
        print(
            f"\n[gvxr] view {view + 1} {item}: {mask.sum()} px, log-attenuation differs by "
            f"median {100 * median:.4f} %, p95 {100 * p95:.4f} %, max {100 * share.max():.3f} %"
        )
        assert mask.sum() > 500, f"the {item} covers pixels in view {view + 1}"
        assert p95 < LOG_ATTENUATION_SHARE, (
            f"view {view + 1}, {item}: log-attenuation differs from gVXR's by "
            f"{100 * p95:.2f} % (p95), more than {100 * LOG_ATTENUATION_SHARE:.0f} %"
        )


# The registration's DRR (issue 28, item 7): its path lengths through each fragment's CT surface
# against gVXR's through the same surface, on the same rays (both average 2 x 2 rays per pixel
# at the same places). Inside the bone, two pixels in from every edge, only the tracing can
# differ, and two exact tracings of the same triangles agree to the float32 file's precision:
# within DRR_MM (p95). Against gVXR's path lengths through the rendered mesh the CT's resampling
# shows too: within RESAMPLED_MM (p95), the bound the CT cylinder's DRR is held to against its
# exact chords at the same 0.75 mm voxels (imaging/tests/registration.rs).
DRR_MM = 0.001
RESAMPLED_MM = 0.42


@pytest.mark.parametrize("view", [0, 1])
def test_the_registrations_drr_agrees_with_gvxrs_path_lengths(scene, view):
    folder, exported, views = scene
    ct = exported["ct_fragments"]
    alone = dict(exported, bodies=[{"name": c["name"], "file": c["file"], "mu_per_m": 0.0} for c in ct])
    _, lengths = render.render_view(folder, alone, view, lengths_of=[c["name"] for c in ct])
    h, w = views[view]["gvxr"].shape
    for c, rendered in zip(ct, FRAGMENTS):
        drr = np.fromfile(folder / c["drr_path_length_mm"][view], dtype="<f4").reshape(h, w)
        ours = lengths[c["name"]]
        mask = erode(ours > 0.0, 2) & erode(drr > 0.0, 2)
        diff = np.abs(drr[mask] - ours[mask])
        resampled = np.abs(drr[mask] - views[view]["lengths"][rendered][mask])
        print(
            f"\n[gvxr] view {view + 1} {c['name']}: {mask.sum()} px; DRR against gVXR through the "
            f"CT surface: median {np.median(diff):.4f} mm, p95 {np.percentile(diff, 95):.4f} mm; "
            f"against gVXR through the rendered mesh: median {np.median(resampled):.3f} mm, "
            f"p95 {np.percentile(resampled, 95):.3f} mm"
        )
        assert mask.sum() > 500
        assert np.percentile(diff, 95) < DRR_MM, f"{c['name']}: p95 {np.percentile(diff, 95):.4f} mm"
        assert np.percentile(resampled, 95) < RESAMPLED_MM, (
            f"{c['name']}: the CT's DRR is {np.percentile(resampled, 95):.3f} mm (p95) off the rendered mesh's"
        )


def edge_crossing(profile, edge, inward, rise=0.05):
    """Sub-pixel column, near `edge`, where a row profile of log-attenuation first rises `rise`
    above its level 5 px outside the edge, walking inward (`inward` = +1 or -1). A level crossing,
    not the steepest point: the mesh's facets make the cortex rise as straight ramps, on which
    the steepest point is not defined."""
    start = edge - 5 * inward
    level = profile[start] + rise
    k = start
    for _ in range(12):
        nxt = k + inward
        if profile[nxt] >= level:
            frac = (level - profile[k]) / (profile[nxt] - profile[k])
            return k + inward * frac
        k = nxt
    return np.nan


def bone_edges(v):
    """Column differences (own - gVXR) of the outer cortex edges along every row that crosses a
    fragment clear of the pins and the coin, inside the field."""
    la_gvxr, la_own = log_attenuation(v["gvxr"]), log_attenuation(v["own"])
    coin = v["lengths"]["coin"] > 0
    shifts = []
    for name in FRAGMENTS:
        bone = v["lengths"][name] > 0
        for row in range(bone.shape[0]):
            columns = np.nonzero(bone[row])[0]
            if len(columns) < 20 or coin[max(row - 6, 0) : row + 7].any():
                continue
            # One run of bone across the row (a fragment's shaft), not its end or a cap.
            if columns[-1] - columns[0] + 1 != len(columns):
                continue
            for edge in (columns[0], columns[-1]):
                window = la_gvxr[row, edge - 6 : edge + 7]
                # Outside the circular field (the project's image is black there), or a pin
                # crosses the cortex here (steel adds far more than bone).
                in_field = (v["own"][row, edge - 6 : edge + 7] > FLOOR).all()
                if window.size == 0 or not in_field or window.max() - window.min() > 2.0:
                    continue
                inward = 1 if edge == columns[0] else -1
                own = edge_crossing(la_own[row], edge, inward)
                gvxr = edge_crossing(la_gvxr[row], edge, inward)
                if np.isfinite(own) and np.isfinite(gvxr):
                    shifts.append(own - gvxr)
    return np.asarray(shifts)


def coin_centres(v):
    """The coin's centre in each image, px (pixel centres at i + 0.5): the centroid of its
    attenuation over the background, over the coin's shadow and a margin. The background is one
    level, the median just outside the shadow in gVXR's image, taken off both images alike."""
    inside = v["lengths"]["coin"] > 0
    grown = ~erode(~inside, 4)
    ring = ~erode(~inside, 8) & ~grown
    la_gvxr, la_own = log_attenuation(v["gvxr"]), log_attenuation(v["own"])
    background = np.median(la_gvxr[ring])
    rows, cols = np.nonzero(grown)

    def centroid(la):
        weight = np.clip(la[rows, cols] - background, 0.0, None)
        return [
            float(np.sum((cols + 0.5) * weight) / weight.sum()),
            float(np.sum((rows + 0.5) * weight) / weight.sum()),
        ]

    return centroid(la_gvxr), centroid(la_own)


@pytest.mark.parametrize("view", [0, 1])
def test_projected_coin_centre_and_bone_edges_agree_with_gvxr(scene, view):
    _, _, views = scene
    v = views[view]
    gvxr_centre, own_centre = coin_centres(v)
    coin_px = float(np.hypot(*(np.subtract(own_centre, gvxr_centre))))
    shifts = bone_edges(v)
    p95 = float(np.percentile(np.abs(shifts), 95))
    print(
        f"\n[gvxr] view {view + 1}: coin centre {coin_px:.4f} px apart; "
        f"{len(shifts)} bone edges differ by median {np.median(shifts):+.4f} px, "
        f"p95 |.| {p95:.4f} px"
    )
    assert coin_px < GEOMETRY_PX, f"view {view + 1}: coin centre {coin_px:.3f} px off"
    assert len(shifts) > 200, f"view {view + 1}: bone edges found along the rows"
    assert p95 < GEOMETRY_PX, f"view {view + 1}: bone edges {p95:.3f} px apart (p95)"


# "The same accuracy": within a fifth of the issue's median targets (0.5 deg, 0.5 mm). The two
# noise draws differ (numpy's Poisson here, the renderer's own there).
SAME_DEG = 0.1
SAME_MM = 0.1
PHOTONS = 1.0e5  # the scenario default (carm.photons_per_pixel)
BLUR_PX = 0.7  # the scenario default (carm.blur_px)


def detector(transmission, field, seed):
    """The project's detector model on a noise-free transmission image: Poisson noise at the
    photon count, Gaussian blur, black outside the field, 16-bit (render.rs)."""
    from skimage.filters import gaussian

    rng = np.random.default_rng(seed)
    t = np.where(field, transmission, 0.0)
    t = rng.poisson(t * PHOTONS) / PHOTONS
    t = gaussian(t, sigma=BLUR_PX, preserve_range=True)
    t = np.where(field, np.clip(t, 0.0, 1.0), 0.0)
    return np.round(t * 65535.0).astype(np.uint16)


def axis_errors(located, truth):
    """Per fragment: the direction's angle (deg, sign-free) and the distance between the located
    and the true fracture-end point (mm)."""
    out = {}
    for side in ("proximal", "distal"):
        a = np.asarray(located[side]["direction"])
        b = np.asarray(truth[side]["direction"])
        angle = np.degrees(np.arccos(min(1.0, abs(a @ b) / np.linalg.norm(a) / np.linalg.norm(b))))
        point = np.linalg.norm(np.subtract(located[side]["point_mm"], truth[side]["point_mm"]))
        out[side] = (float(angle), float(point))
    return out


def test_the_chain_on_gvxr_views_is_as_accurate_as_on_the_projects_own(
    scene, tmp_path, robossis_bin
):
    folder, _, views = scene
    own_dir = tmp_path / "own"
    scenario = write_scenario(tmp_path / "noisy.toml", PHOTONS, BLUR_PX)
    run(robossis_bin, "xray", "render", scenario, "--out", own_dir)
    gvxr_dir = tmp_path / "gvxr"
    gvxr_dir.mkdir()
    for k, v in enumerate(views):
        name = f"view{k + 1}"
        field = v["own"] > 0.0
        Image.fromarray(detector(v["gvxr"], field, seed=k + 1)).save(gvxr_dir / f"{name}.png")
        shutil.copy(folder / f"{name}.json", gvxr_dir / f"{name}.json")
    results = {}
    for label, d in [("own", own_dir), ("gvxr", gvxr_dir)]:
        out = subprocess.run(
            [str(robossis_bin), "xray", "locate", d / "view1.png", d / "view2.png", "--json", "-"],
            capture_output=True,
            text=True,
        )
        assert out.returncode == 0, f"xray locate on the {label} views: {out.stderr}"
        located = json.loads(out.stdout)
        truth = json.loads((d / "view1.json").read_text())["truth"]
        results[label] = axis_errors(located, truth)
        thetas = located["views_theta_deg"]
        print(
            f"\n[gvxr] chain on {label} views: theta {thetas[0]:+.3f} / {thetas[1]:+.3f} deg; "
            + "; ".join(
                f"{side} {a:.3f} deg, end {p:.2f} mm" for side, (a, p) in results[label].items()
            )
        )
    for side in ("proximal", "distal"):
        (a_own, p_own), (a_gvxr, p_gvxr) = results["own"][side], results["gvxr"][side]
        assert abs(a_gvxr - a_own) < SAME_DEG, (
            f"{side} direction: {a_gvxr:.3f} deg off on gVXR's views, {a_own:.3f} on the own"
        )
        assert abs(p_gvxr - p_own) < SAME_MM, (
            f"{side} fracture end: {p_gvxr:.2f} mm off on gVXR's views, {p_own:.2f} on the own"
        )


def test_a_detector_half_a_pixel_off_fails_the_geometry_check(scene):
    """The geometry check can fail: gVXR's detector moved half a pixel along its columns moves
    the coin and every edge by half a pixel, past the 0.3 px limit."""
    import copy

    folder, exported, views = scene
    moved = copy.deepcopy(exported)
    view = moved["views"][0]
    view["detector_centre_mm"] = list(
        np.add(view["detector_centre_mm"], 0.5 * view["pixel_pitch_mm"] * np.asarray(view["u"]))
    )
    transmission, lengths = render.render_view(folder, moved, 0, lengths_of=["coin", *FRAGMENTS])
    v = dict(views[0], gvxr=transmission, lengths=lengths)
    gvxr_centre, own_centre = coin_centres(v)
    coin_px = float(np.hypot(*(np.subtract(own_centre, gvxr_centre))))
    shifts = bone_edges(v)
    print(
        f"\n[gvxr] detector moved 0.5 px: coin centre {coin_px:.3f} px apart, "
        f"bone edges median {np.median(shifts):+.3f} px"
    )
    assert coin_px > GEOMETRY_PX
    assert abs(np.median(shifts)) > GEOMETRY_PX


# An intensifier's distortion on gVXR's views (intensifier.py: a spherical input screen and a
# turn growing as rho^1.5, neither of the renderer's nor of the calibration's form). The limits
# are those of imaging/tests/distortion.rs: the correction's shape error a fifth of a pixel,
# under a tenth of the 0.5 mm target at the detector; its scale within 500 ppm and its turn
# within 0.05 deg, each under a tenth of the target over 100 mm. The chain on the corrected
# views: within half the issue's median targets of the chain on the undistorted ones (the
# correction resamples the noise).
SHAPE_PX = 0.2
SCALE_PPM = 500.0
TURN_DEG = 0.05
CORRECTED_DEG = 0.25
CORRECTED_MM = 0.25


def test_a_grid_shot_corrects_an_intensifier_the_project_did_not_model(
    scene, tmp_path, robossis_bin
):
    import intensifier

    folder, _, views = scene
    sidecar = views[0]["sidecar"]
    tube = intensifier.Intensifier(sidecar)
    shape = views[0]["gvxr"].shape
    seen_dir, flat_dir = tmp_path / "seen", tmp_path / "flat"
    seen_dir.mkdir()
    flat_dir.mkdir()
    field = tube.field(shape)
    for k, v in enumerate(views):
        name = f"view{k + 1}"
        seen = tube.warp(v["gvxr"])
        Image.fromarray(detector(seen, field, seed=k + 1)).save(seen_dir / f"{name}.png")
        Image.fromarray(detector(v["gvxr"], field, seed=k + 1)).save(flat_dir / f"{name}.png")
        for d in (seen_dir, flat_dir):
            shutil.copy(folder / f"{name}.json", d / f"{name}.json")
    grid = tube.grid_shot(shape)
    Image.fromarray(detector(grid, field, seed=3)).save(seen_dir / "grid.png")
    plain = {k: v for k, v in sidecar.items() if k != "truth"}
    (seen_dir / "grid.json").write_text(json.dumps(plain))
    out = subprocess.run(
        [
            str(robossis_bin), "xray", "calibrate", seen_dir / "grid.png",
            "--pitch-mm", str(intensifier.GRID_PITCH_MM),
            "--bead-mm", str(intensifier.BEAD_DIAMETER_MM),
            "--json", seen_dir / "cal.json",
        ],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, f"xray calibrate: {out.stderr}"
    cal = json.loads((seen_dir / "cal.json").read_text())
    radius = tube.radius_px
    rho, angle = np.meshgrid(np.linspace(0, radius, 41), np.linspace(0, 2 * np.pi, 144, endpoint=False))
    q = np.stack([tube.principal[0] + rho * np.cos(angle), tube.principal[1] + rho * np.sin(angle)], -1)
    q = q.reshape(-1, 2)
    truth = tube.ideal_from_seen(q)
    fitted = intensifier.fitted_ideal_from_seen(cal["correction"], q)
    shape_px, scale_ppm, turn_deg = intensifier.compare(fitted, truth)
    shift = np.hypot(*(truth - q).T).max()
    print(
        f"\n[gvxr] intensifier (pincushion {100 * tube.edge_pincushion():.1f} % at the edge, "
        f"S {intensifier.TURN_DEG} deg as rho^{intensifier.TURN_POWER}, shifts up to {shift:.1f} px): "
        f"{cal['beads_used']} beads, degree {cal['degree']}, rms {cal['fit_rms_px']:.3f} px; "
        f"correction against the truth: shape {shape_px:.3f} px, scale {scale_ppm:+.0f} ppm, "
        f"turn {turn_deg:+.4f} deg"
    )
    assert shift > 20.0
    assert shape_px < SHAPE_PX and abs(scale_ppm) < SCALE_PPM and abs(turn_deg) < TURN_DEG
    results = {}
    for label, d, extra in [
        ("undistorted", flat_dir, []),
        ("uncorrected", seen_dir, []),
        ("corrected", seen_dir, ["--distortion", seen_dir / "cal.json"]),
    ]:
        out = subprocess.run(
            [str(robossis_bin), "xray", "locate", d / "view1.png", d / "view2.png", "--json", "-", *extra],
            capture_output=True,
            text=True,
        )
        if out.returncode != 0:
            results[label] = out.stderr.strip()
            print(f"[gvxr] intensifier, {label} views: exit {out.returncode}: {results[label]}")
            continue
        truth_axes = json.loads((d / "view1.json").read_text())["truth"]
        results[label] = axis_errors(json.loads(out.stdout), truth_axes)
        print(
            f"[gvxr] intensifier, {label} views: "
            + "; ".join(f"{s} {a:.3f} deg, end {p:.2f} mm" for s, (a, p) in results[label].items())
        )
    # Uncorrected, the chain refuses or is worse; corrected, it is as good as undistorted.
    assert isinstance(results["uncorrected"], str) or any(
        results["uncorrected"][s][1] > results["undistorted"][s][1] + CORRECTED_MM
        for s in ("proximal", "distal")
    )
    for side in ("proximal", "distal"):
        (a_flat, p_flat), (a_fixed, p_fixed) = results["undistorted"][side], results["corrected"][side]
        assert a_fixed < a_flat + CORRECTED_DEG and p_fixed < p_flat + CORRECTED_MM, (
            f"{side}: corrected {a_fixed:.3f} deg, {p_fixed:.2f} mm; "
            f"undistorted {a_flat:.3f} deg, {p_flat:.2f} mm"
        )


# Registration on gVXR's renders (issue 28, item 7): view pairs from AP to 80 deg, the pins in
# view and out of it, the fragments overlapping in one view. Each scene is exported, rendered by
# gVXR (one energy, no scatter) with the project's detector model added, and run through the
# whole chain as the scenario's views (`[acquisition] source = "files"`): the fragments'
# CT meshes (the scenario's fragments resampled on 0.75 mm voxels and segmented again) are
# registered to gVXR's images. The issue's targets over the pairs: every pair located; the axes
# within 0.3 deg and 0.3 mm at the median; the plan's end against the intact bone within
# 0.5 mm / 0.5 deg / 1 deg axial at the median and none beyond 2 mm / 2 deg / 3 deg.
REGISTRATION_CASES = {
    "default views, pins in view": "[carm]\nview_angles_deg = [-45.0, 45.0]\n",
    "AP and 70 deg": "[carm]\nview_angles_deg = [0.0, 70.0]\n",
    "pins out of view, 20 and 80 deg": "[pins]\nin_view = false\n[carm]\nview_angles_deg = [20.0, 80.0]\n",
    "overlapping in one view": (
        "[fracture]\nlevel = 0.54305487\nobliquity_deg = -18.60861941\noverlap_mm = 34.55355036\n"
        "translation_mm = [-11.18864377, 31.24603269]\nangulation_deg = [-2.542107584, -7.065578997]\n"
        "rotation_deg = -4.148601037\n[carm]\nview_angles_deg = [-44.56897316, 66.21168317]\n"
    ),
}
AXIS_MEDIAN = (0.3, 0.3)  # deg, mm
END_MEDIAN = (0.5, 0.5, 1.0)  # mm, deg, deg axial
END_WORST = (2.0, 2.0, 3.0)


def with_carm(text, extra):
    """`text` with `extra` lines added to its [carm] section (or a new one)."""
    if "[carm]\n" in text:
        return text.replace("[carm]\n", "[carm]\n" + extra, 1)
    return text + "[carm]\n" + extra


def registered_on_gvxr(robossis_bin, folder, text):
    """The report of the whole chain run on gVXR's renders of the scene `text` describes."""
    folder.mkdir()
    plain = folder / "plain.toml"
    plain.write_text(with_carm(text, "photons_per_pixel = 0.0\nblur_px = 0.0\n"))
    run(robossis_bin, "export", "xray-scene", plain, "--out", folder)
    run(robossis_bin, "xray", "render", plain, "--out", folder)
    _, exported = render.load_scene(folder)
    views = folder / "views"
    views.mkdir()
    for k in range(2):
        transmission, _ = render.render_view(folder, exported, k)
        field = read_transmission(folder / f"view{k + 1}.png") > 0.0
        Image.fromarray(detector(transmission, field, seed=k + 1)).save(views / f"view{k + 1}.png")
        shutil.copy(folder / f"view{k + 1}.json", views / f"view{k + 1}.json")
    files = folder / "files.toml"
    files.write_text(
        text + '\n[acquisition]\nsource = "files"\nviews = ["views/view1.png", "views/view2.png"]\n'
    )
    report = folder / "report.json"
    out = subprocess.run(
        [str(robossis_bin), "run", str(files), "--quiet", "--report", str(report), "--rrd", str(folder / "r.rrd")],
        capture_output=True,
        text=True,
    )
    assert report.exists(), f"no report: {out.stderr}"
    return out.returncode, json.loads(report.read_text()), out.stderr


def test_registration_on_gvxr_views_meets_the_issues_targets(tmp_path, robossis_bin):
    axes, ends = [], []
    for name, text in REGISTRATION_CASES.items():
        code, report, stderr = registered_on_gvxr(
            robossis_bin, tmp_path / name.replace(" ", "_").replace(",", ""), text
        )
        imaging = report["imaging"]
        assert imaging.get("registration") is not None, f"{name}: not registered: {stderr}"
        for side in ("proximal", "distal"):
            e = imaging[f"{side}_axis_error"]
            axes.append((e["direction_deg"], e["point_mm"]))
        e = report["final_error_parts"]["plan_end_against_intact"]
        ends.append((e["translation_mm"], e["angulation_deg"], abs(e["rotation_deg"])))
        print(
            f"\n[gvxr] registered {name}: exit {code}; axes "
            + ", ".join(f"{a:.3f} deg / {p:.3f} mm" for a, p in axes[-2:])
            + f"; plan's end {ends[-1][0]:.3f} mm, {ends[-1][1]:.3f} deg, {ends[-1][2]:.3f} deg axial;"
            f" solve {imaging['registration']['seconds']['solve']:.2f} s,"
            f" rotation from {imaging['registration']['rotation_read_from']}"
        )
    axis_median = np.median(np.asarray(axes), axis=0)
    end_median = np.median(np.asarray(ends), axis=0)
    end_worst = np.max(np.asarray(ends), axis=0)
    print(
        f"[gvxr] registration over {len(REGISTRATION_CASES)} pairs: axes median "
        f"{axis_median[0]:.3f} deg / {axis_median[1]:.3f} mm; plan's end median "
        f"{end_median[0]:.3f} mm, {end_median[1]:.3f} deg, {end_median[2]:.3f} deg; worst "
        f"{end_worst[0]:.3f} mm, {end_worst[1]:.3f} deg, {end_worst[2]:.3f} deg"
    )
    assert np.all(axis_median <= AXIS_MEDIAN), axis_median
    assert np.all(end_median <= END_MEDIAN), end_median
    assert np.all(end_worst <= END_WORST), end_worst
