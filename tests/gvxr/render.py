"""Render a scene exported by `robossis export xray-scene` with gVirtualXray (gVXR), the
independent X-ray simulator: the same meshes, attenuation and C-arm rig, one energy.

gVXR traces each mesh on the GPU pipeline (here Mesa's CPU rasteriser through EGL) and sums
mu x path length over the meshes, as the project's renderer does with its net attenuation. The
project's renderer averages 2 x 2 rays per pixel; gVXR takes one ray per pixel centre, so it renders
at twice the resolution and half the pitch and averages each 2 x 2 block of transmission: the same
ray positions, so the comparison is of the tracing, not of the sampling.
"""
import contextlib
import json
import os
import pathlib
import sys
import tempfile

import numpy as np

SUPERSAMPLE = 2  # the project's RenderOptions::default().supersample


def _gvxr():
    from gvxrPython3 import gvxr  # imported late: the module opens a log on import

    return gvxr


_CONTEXT = []
LOG = pathlib.Path(tempfile.gettempdir()) / "robossis-gvxr.log"


@contextlib.contextmanager
def quiet():
    """gVXR's C++ core logs every step to the process's stdout and stderr: send them to LOG
    (its errors still reach Python as exceptions)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with open(LOG, "ab") as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)


def context():
    """One headless EGL context per process (gVXR keeps global state)."""
    with quiet():
        gvxr = _gvxr()
        if not _CONTEXT:
            gvxr.createNewContext("EGL")
            _CONTEXT.append(True)
    return gvxr


def load_scene(folder):
    folder = pathlib.Path(folder)
    scene = json.loads((folder / "scene.json").read_text())
    return folder, scene


def render_view(folder, scene, view_index, lengths_of=(), energy_kev=60.0, beam=None):
    """One view of the exported scene: the transmission I / I0 (rows x columns, the project's
    pixel grid) and, for each body named in `lengths_of`, gVXR's path length through it, mm.

    By default every body with its exported attenuation at one energy. With `beam`, a pair
    (bins, materials): gVXR's own polychromatic image of the bodies named in `materials`
    alone, each {name: (element symbols, weight fractions, density g/cm^3)}, under the
    spectrum `bins` [(keV, photons)], with gVXR's attenuation data and detector."""
    gvxr = context()
    with quiet():
        return _render(gvxr, folder, scene, view_index, lengths_of, energy_kev, beam)


def _render(gvxr, folder, scene, view_index, lengths_of, energy_kev, beam):
    view = scene["views"][view_index]
    if view["projection"] != "perspective":
        raise ValueError("only the perspective C-arm is set up here")
    w, h = view["size_px"]
    n = SUPERSAMPLE
    pitch = view["pixel_pitch_mm"] / n
    gvxr.removePolygonMeshesFromSceneGraph()
    gvxr.setSourcePosition(*view["source_mm"], "mm")
    gvxr.usePointSource()
    if beam is None:
        gvxr.setMonoChromaticPerPixelAtSDD(energy_kev, "keV", 1000)
    else:
        gvxr.resetBeamSpectrum()
        for energy, photons in beam[0]:
            gvxr.addEnergyBinToSpectrum(float(energy), "keV", float(photons))
    gvxr.setDetectorPosition(*view["detector_centre_mm"], "mm")
    # gVXR's image columns run along its right vector and its rows along its up vector, and it
    # needs right = beam x up (else the detector faces away and sees nothing): the project's u
    # and v are exactly that (u = w x v), so right = u and up = v, with no flip.
    gvxr.setDetectorUpVector(*view["v"])
    gvxr.setDetectorRightVector(*view["u"])
    gvxr.setDetectorNumberOfPixels(w * n, h * n)
    gvxr.setDetectorPixelSize(pitch, pitch, "mm")
    labels = {}
    for k, body in enumerate(scene["bodies"]):
        if beam is not None and body["name"] not in beam[1]:
            continue
        label = f"b{k}"
        labels[body["name"]] = label
        gvxr.loadMeshFile(label, str(folder / body["file"]), "mm")
        if beam is None:
            # gVXR takes mu in 1/cm.
            gvxr.setLinearAttenuationCoefficient(label, body["mu_per_m"] / 100.0, "cm-1")
        else:
            symbols, weights, density = beam[1][body["name"]]
            gvxr.setMixture(label, list(symbols), list(weights))
            gvxr.setDensity(label, float(density), "g/cm3")
    image = np.asarray(gvxr.computeXRayImage(), dtype=np.float64)
    white = np.asarray(gvxr.getWhiteImage(), dtype=np.float64)

    def pixels(a):
        return a.reshape(h, n, w, n).mean(axis=(1, 3))

    # gVXR's L-buffers are in cm (a 1.75 mm coin at 45 deg reads 0.26): to mm.
    lengths = {
        name: 10.0 * pixels(np.asarray(gvxr.computeLBuffer(labels[name]), dtype=np.float64))
        for name in lengths_of
    }
    return pixels(image / white), lengths
