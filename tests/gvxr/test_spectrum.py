"""The polychromatic renderer against independent references (issue 13, part 2).

- The materials: each one's attenuation against energy, as the renderer's tables hold it,
  against gVirtualXray's database over the tube's bins. gVXR's data are xraylib's, the tables'
  source, so this checks the generated tables and their energy grid, not the data: the data are
  checked against NIST's tables by hand in `imaging/src/scene/materials.rs`.
- The tube: the renderer's Kramers spectrum (80 kVp, 2.5 mm Al) against SpekPy's tungsten-tube
  model, as the detector sees them: the mean energy, and the beam hardening through the coin and
  through bone in the thigh.
- The render: `robossis xray render` with `spectrum = "tube"` against the same beam computed
  from gVXR's path lengths (its L-buffers) through every exported body, with gVXR's attenuation
  data, bin by bin: the log-attenuation inside the bone and the coin within 2 %.
- The detector: gVXR's own polychromatic image (its energy integration) of the coin and a bone
  fragment against that bin sum, which weights each photon by its energy: within 2 % (weighting
  photons alike instead is 9 % off in the coin).

The scene is the default one at 512 x 512 px of 0.6 mm (the same field), to keep the gVXR
path lengths small. The figures are printed (pytest -s).
"""
import importlib.util
import json
import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).parent))
import render  # noqa: E402
from test_gvxr import (  # noqa: E402
    FLOOR,
    FRAGMENTS,
    LOG_ATTENUATION_SHARE,
    erode,
    log_attenuation,
    read_transmission,
    run,
)

ROOT = pathlib.Path(__file__).resolve().parents[2]
KVP, FILTRATION_MM_AL = 80.0, 2.5
REFERENCE_KEV = 60.0
# Atomic numbers of the elements in the materials' compositions.
Z = {"H": 1, "C": 6, "N": 7, "O": 8, "Na": 11, "Mg": 12, "Al": 13, "Si": 14, "P": 15,
     "S": 16, "Cl": 17, "K": 19, "Ca": 20, "Cr": 24, "Mn": 25, "Fe": 26, "Ni": 28, "Cu": 29,
     "Mo": 42}
# The Rust names of scripts/attenuation_tables.py against the export's material names.
EXPORT_NAME = {"MUSCLE": "muscle", "CORTICAL_BONE": "cortical_bone", "MARROW": "marrow",
               "CUPRONICKEL": "cupronickel", "STEEL": "steel", "ALUMINIUM": "aluminium"}


def compositions():
    """The materials' densities and weight fractions, as the table generator has them."""
    spec = importlib.util.spec_from_file_location(
        "attenuation_tables", ROOT / "scripts" / "attenuation_tables.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return {EXPORT_NAME[name]: (density, fractions)
            for name, _, density, fractions in module.MATERIALS}


def gvxr_mu_per_m(gvxr, density, fractions, energy_kev):
    """gVXR's linear attenuation of a mixture by weight, 1/m."""
    total = sum(fractions.values())
    mass = sum(w * gvxr.getMassAttenuationFromElement(Z[s], float(energy_kev), "keV")
               for s, w in fractions.items()) / total
    return mass * density * 100.0


@pytest.fixture(scope="module")
def tube_scene(tmp_path_factory, robossis_bin):
    folder = tmp_path_factory.mktemp("gvxr_tube")
    scenario = folder / "tube.toml"
    scenario.write_text(
        "[carm]\nview_angles_deg = [-45.0, 45.0]\nphotons_per_pixel = 0.0\nblur_px = 0.0\n"
        "size_px = [512, 512]\npixel_pitch_mm = 0.6\n"
        f'spectrum = "tube"\ntube_voltage_kvp = {KVP}\nfiltration_mm_al = {FILTRATION_MM_AL}\n'
    )
    run(robossis_bin, "export", "xray-scene", scenario, "--out", folder)
    run(robossis_bin, "xray", "render", scenario, "--out", folder)
    return render.load_scene(folder)


def test_the_materials_energy_dependence_agrees_with_gvxrs_database(tube_scene):
    _, exported = tube_scene
    gvxr = render.context()
    energies = [e for e, _ in exported["spectrum"]]
    worst = {}
    with render.quiet():
        for name, (density, fractions) in compositions().items():
            ours = np.array(exported["mu_per_m_at_bins"][name])
            reference = exported["reference_mu_per_m"][name]
            theirs = np.array([gvxr_mu_per_m(gvxr, density, fractions, e) for e in energies])
            at_60 = gvxr_mu_per_m(gvxr, density, fractions, REFERENCE_KEV)
            # The energy dependence: each relative to its value at 60 keV.
            share = np.abs((ours / reference) / (theirs / at_60) - 1.0)
            worst[name] = (share.max(), energies[int(share.argmax())])
    for name, (share, energy) in worst.items():
        print(f"\n[spectrum] {name}: mu(E) / mu(60 keV) differs from gVXR's by at most "
              f"{100 * share:.2f} % (at {energy:.0f} keV)")
    for name, (share, energy) in worst.items():
        assert share < LOG_ATTENUATION_SHARE, f"{name} at {energy} keV: {100 * share:.2f} %"


def test_the_kramers_tube_hardens_through_the_coin_and_bone_as_spekpys_does(tube_scene):
    import spekpy
    _, exported = tube_scene
    ours = np.array(exported["spectrum"])
    spek = spekpy.Spek(kvp=KVP, th=12.0)
    spek.filter("Al", FILTRATION_MM_AL)
    k, fluence = spek.get_spectrum()
    # To the renderer's 1 keV bins (10 keV up), as an energy-integrating detector sees them.
    edges = np.arange(9.5, KVP + 0.5)
    signal, _ = np.histogram(k, bins=edges, weights=k * fluence)
    centres = 0.5 * (edges[:-1] + edges[1:])
    theirs = np.column_stack([centres, signal / signal.sum()])
    mu = {name: dict(zip([e for e, _ in exported["spectrum"]], values))
          for name, values in exported["mu_per_m_at_bins"].items()}

    def log_attenuation_through(spectrum, path):
        t = sum(w * np.exp(-sum(mu[m][e] * length for m, length in path))
                for e, w in spectrum if e in mu["muscle"])
        kept = sum(w for e, w in spectrum if e in mu["muscle"])
        return -np.log(t / kept)

    coin = [("cupronickel", 1.75e-3)]
    bone = [("cortical_bone", 0.015), ("muscle", 0.12)]
    mean = {name: (s[:, 0] * s[:, 1]).sum() for name, s in [("ours", ours), ("spekpy", theirs)]}
    print(f"\n[spectrum] mean detected energy: Kramers {mean['ours']:.1f} keV, "
          f"SpekPy {mean['spekpy']:.1f} keV")
    for item, path in [("coin (1.75 mm)", coin), ("bone (15 mm in 120 mm of muscle)", bone)]:
        a_ours = log_attenuation_through(ours, path)
        a_theirs = log_attenuation_through(theirs, path)
        print(f"[spectrum] {item}: -ln T = {a_ours:.3f} (Kramers) against {a_theirs:.3f} "
              f"(SpekPy), {100 * (a_ours / a_theirs - 1):+.1f} %")
        # Kramers' thick-target law lacks the anode's self-absorption and its K lines, so its
        # beam is softer; what it must get right for the detection is that the beam hardens,
        # and by about as much: within 15 % of SpekPy's attenuation.
        assert abs(a_ours / a_theirs - 1.0) < 0.15, item


def test_the_polychromatic_render_agrees_with_gvxr_path_lengths_and_attenuation(tube_scene):
    folder, exported = tube_scene
    gvxr = render.context()
    names = [b["name"] for b in exported["bodies"]]
    comp = compositions()
    energies = [e for e, _ in exported["spectrum"]]
    weights = np.array([w for _, w in exported["spectrum"]])
    with render.quiet():
        # gVXR's attenuation of each material at each bin, with DESIGN's level at 60 keV.
        mu = {}
        for name, (density, fractions) in comp.items():
            at_60 = gvxr_mu_per_m(gvxr, density, fractions, REFERENCE_KEV)
            reference = exported["reference_mu_per_m"][name]
            mu[name] = np.array([gvxr_mu_per_m(gvxr, density, fractions, e) / at_60 * reference
                                 for e in energies])
    for view in range(2):
        _, lengths = render.render_view(folder, exported, view, lengths_of=names)
        own = read_transmission(folder / f"view{view + 1}.png")
        # Path length per material, m (signed: a body adds its material, less what it displaces).
        per_material = {}
        for body in exported["bodies"]:
            for material, share in body["materials"].items():
                path_m = share * lengths[body["name"]] * 1e-3
                per_material[material] = per_material.get(material, 0.0) + path_m
        transmission = np.zeros(own.shape)
        for k, w in enumerate(weights):
            integral = sum(mu[m][k] * length for m, length in per_material.items())
            transmission += w * np.exp(-integral)
        la_gvxr, la_own = log_attenuation(transmission), log_attenuation(own)
        readable = own > FLOOR
        for item, parts in [("coin", ["coin"]), ("bone", FRAGMENTS)]:
            inside = np.zeros(own.shape, bool)
            for name in parts:
                inside |= lengths[name] > 0.0
            mask = erode(inside, 2) & readable
            share = np.abs(la_gvxr[mask] - la_own[mask]) / la_own[mask]
            p95 = np.percentile(share, 95)
            print(f"\n[spectrum] view {view + 1} {item}, 80 kVp: {mask.sum()} px, log-attenuation "
                  f"differs from gVXR's by median {100 * np.median(share):.3f} %, p95 "
                  f"{100 * p95:.3f} %")
            assert mask.sum() > 100, f"the {item} covers pixels in view {view + 1}"
            assert p95 < LOG_ATTENUATION_SHARE, f"view {view + 1} {item}: {100 * p95:.2f} %"


def test_gvxrs_own_polychromatic_image_is_the_renderers_sum_over_the_bins(tube_scene):
    """gVXR's own polychromatic image (its energy integration and detector) of the coin and a
    bone fragment in air, against the renderer's formula `sum_k w_k exp(-mu(E_k) L)`, `w_k` the
    bins' shares of an energy-integrating detector's signal, on gVXR's path lengths and data:
    this checks the detector's weighting (each photon by its energy), which the path-length
    check above takes as given."""
    folder, exported = tube_scene
    gvxr = render.context()
    comp = compositions()
    bodies = {"coin": "cupronickel", FRAGMENTS[0]: "cortical_bone"}
    materials = {name: (list(comp[m][1].keys()), list(comp[m][1].values()), comp[m][0])
                 for name, m in bodies.items()}
    # Photons per bin: the signal share over the energy.
    bins = [(e, w / e) for e, w in exported["spectrum"]]
    weights = np.array([w for _, w in exported["spectrum"]])
    energies = [e for e, _ in exported["spectrum"]]
    with render.quiet():
        mu = {m: np.array([gvxr_mu_per_m(gvxr, comp[m][0], comp[m][1], e) for e in energies])
              for m in bodies.values()}
    image, lengths = render.render_view(
        folder, exported, 0, lengths_of=list(bodies), beam=(bins, materials)
    )
    # gVXR traces 2 x 2 rays per pixel and the L-buffers are pixel means: compare away from
    # edges, where the path length is smooth.
    formula = np.zeros(image.shape)
    for k, w in enumerate(weights):
        formula += w * np.exp(-sum(mu[m][k] * lengths[n] * 1e-3 for n, m in bodies.items()))
    for name in bodies:
        mask = erode(lengths[name] > 0.0, 2)
        share = np.abs(log_attenuation(image[mask]) - log_attenuation(formula[mask])) / (
            log_attenuation(formula[mask]))
        p95 = np.percentile(share, 95)
        print(f"\n[spectrum] gVXR's polychromatic {name}: {mask.sum()} px, log-attenuation "
              f"differs from the bin sum by median {100 * np.median(share):.3f} %, p95 "
              f"{100 * p95:.3f} %")
        assert mask.sum() > 100
        assert p95 < LOG_ATTENUATION_SHARE, f"{name}: {100 * p95:.2f} %"
