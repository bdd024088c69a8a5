"""DICOM input against files written by an independent writer (pydicom): a rendered view stored
at 12 and 16 bits, MONOCHROME2 and MONOCHROME1, with a rescale and junk in the unused high
bits, reads back to the same detection as its PNG; the geometry comes from the DICOM tags over
the sidecar; a compressed transfer syntax is refused with a message."""
import json
import subprocess

import numpy as np
import pytest
from PIL import Image
from pydicom.dataset import Dataset, FileMetaDataset
from pydicom.encaps import encapsulate
from pydicom.uid import JPEG2000Lossless, ExplicitVRLittleEndian, generate_uid

DX_FOR_PROCESSING = "1.2.840.10008.5.1.4.1.1.1.1.1"


@pytest.fixture(scope="module")
def view(robossis_bin, tmp_path_factory):
    """The default scenario's first view: transmission in [0, 1], its sidecar, its detection."""
    out = tmp_path_factory.mktemp("dicom")
    subprocess.run([str(robossis_bin), "xray", "render", "--out", str(out)], check=True, capture_output=True)
    png = out / "view1.png"
    transmission = np.asarray(Image.open(png), dtype=np.float64) / 65535.0
    side = json.loads((out / "view1.json").read_text())
    detection = detect(robossis_bin, png)
    return out, transmission, side, detection


def detect(robossis_bin, path):
    done = subprocess.run([str(robossis_bin), "xray", "detect", str(path), "--json", "-"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def write(path, stored, side, bits, photometric, slope=1.0, intercept=0.0, syntax=ExplicitVRLittleEndian, pixel_data=None):
    """A DX image as pydicom writes it, with the C-arm geometry in its tags."""
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = DX_FOR_PROCESSING
    meta.MediaStorageSOPInstanceUID = generate_uid()
    meta.TransferSyntaxUID = syntax
    ds = Dataset()
    ds.file_meta = meta
    ds.SOPClassUID = DX_FOR_PROCESSING
    ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
    ds.Modality = "DX"
    ds.Rows, ds.Columns = stored.shape
    ds.SamplesPerPixel = 1
    ds.BitsAllocated = 16
    ds.BitsStored = bits
    ds.HighBit = bits - 1
    ds.PixelRepresentation = 0
    ds.PhotometricInterpretation = photometric
    ds.RescaleSlope = f"{slope}"
    ds.RescaleIntercept = f"{intercept}"
    g = side  # the sidecar's geometry fields are at its top level
    ds.ImagerPixelSpacing = [g["pixel_pitch_mm"], g["pixel_pitch_mm"]]
    ds.DistanceSourceToDetector = g["source_to_detector_mm"]
    ds.DistanceSourceToIsocenter = g["source_to_isocenter_mm"]
    ds.DistanceSourceToPatient = g["source_to_isocenter_mm"] - 75.0  # the skin, nearer
    # The C-arm's reported angle as the sidecar gives it (the render's readout).
    ds.PositionerPrimaryAngle = g.get("reported_angle_deg", -45.0 if g["angle_sign"] < 0 else 45.0)
    ds.PixelData = pixel_data if pixel_data is not None else stored.astype("<u2").tobytes()
    if pixel_data is not None:
        ds["PixelData"].VR = "OB"
    ds.save_as(path, enforce_file_format=True)
    # The sidecar gives what DICOM cannot (the marker, the field), with a wrong pitch and
    # isocentre: the tags must win.
    wrong = dict(side)
    wrong["pixel_pitch_mm"] = 0.5
    wrong["source_to_isocenter_mm"] = 700.0
    path.with_suffix(".json").write_text(json.dumps(wrong))


@pytest.mark.parametrize(
    "bits, photometric, slope, intercept, junk",
    [(12, "MONOCHROME2", 1.0, 0.0, False), (16, "MONOCHROME1", 0.5, 100.0, False), (12, "MONOCHROME1", 2.0, -50.0, True)],
)
def test_a_dicom_view_detects_like_its_png(view, robossis_bin, bits, photometric, slope, intercept, junk):
    out, transmission, side, expected = view
    top = 2**bits - 1
    if photometric == "MONOCHROME2":
        # transmission = out / out_max, out = slope * stored + intercept (intercept 0 here)
        assert intercept == 0.0
        stored = np.round(top * transmission)
    else:
        # transmission = (out_max - out) / (out_max - out_min) = 1 - stored / top
        stored = np.round(top * (1.0 - transmission))
    stored = stored.astype(np.uint16)
    if junk:
        stored |= np.uint16(0xF000)  # bits above BitsStored carry overlay junk: masked off
    path = out / f"v_{bits}_{photometric}.dcm"
    write(path, stored, side, bits, photometric, slope, intercept)
    got = detect(robossis_bin, path)
    assert got["theta_deg"] == pytest.approx(expected["theta_deg"], abs=0.05)
    # The tags' pitch (0.3 mm) and isocentre (650 mm), not the sidecar's 0.5 and 700.
    assert got["scale_mm_per_px"] == pytest.approx(expected["scale_mm_per_px"], rel=2e-3)
    for f in ("proximal", "distal"):
        a, b = np.array(got["fragments"][f]["end_px"]), np.array(expected["fragments"][f]["end_px"])
        assert np.linalg.norm(a - b) < 1.0, (f, a, b)


def test_a_compressed_dicom_is_refused_with_a_message(view, robossis_bin):
    out, transmission, side, _ = view
    path = out / "compressed.dcm"
    stored = np.zeros((64, 64), dtype=np.uint16)
    write(path, stored, side, 16, "MONOCHROME2", syntax=JPEG2000Lossless, pixel_data=encapsulate([b"\xff\x4f\xff\x51 not a codestream"]))
    done = subprocess.run([str(robossis_bin), "xray", "detect", str(path)], capture_output=True, text=True)
    assert done.returncode == 2, done.stderr
    assert "compressed" in done.stderr and "1.2.840.10008.1.2.4.90" in done.stderr, done.stderr


def test_a_dicom_pair_goes_through_run_to_the_synthetic_plan(robossis_bin, root, tmp_path):
    """Both of the default scenario's views stored as 16-bit DICOM (MONOCHROME2, the geometry in
    the tags) and run with `[acquisition] source = "files"`: the run detects, registers, plans,
    checks and simulates from them, and its plan is the synthetic run's to the last digit (the
    tags hold the same pitch and distances, and 16 bits hold the PNG's values)."""
    subprocess.run([str(robossis_bin), "xray", "render", "--out", str(tmp_path)], check=True, capture_output=True)
    for k in (1, 2):
        png = tmp_path / f"view{k}.png"
        side = json.loads((tmp_path / f"view{k}.json").read_text())
        stored = np.asarray(Image.open(png), dtype=np.uint16)
        dcm = tmp_path / f"dicom{k}.dcm"
        write(dcm, stored, side, 16, "MONOCHROME2")
        # The sidecar beside the DICOM gives what the tags cannot (the marker, the field).
        (tmp_path / f"dicom{k}.json").write_text(json.dumps(side))
    scenario = tmp_path / "dicom.toml"
    scenario.write_text((root / "scenarios" / "default.toml").read_text()
                        + '\n[acquisition]\nsource = "files"\nviews = ["dicom1.dcm", "dicom2.dcm"]\n')
    reports = {}
    for name, path in (("synthetic", root / "scenarios" / "default.toml"), ("dicom", scenario)):
        out = tmp_path / f"{name}.json"
        done = subprocess.run([str(robossis_bin), "run", str(path), "--quiet", "--report", str(out),
                               "--rrd", str(tmp_path / f"{name}.rrd")], capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
        reports[name] = json.loads(out.read_text())
    assert reports["dicom"]["plan"] == reports["synthetic"]["plan"]
    assert reports["dicom"]["steps"] == reports["synthetic"]["steps"]
    assert reports["dicom"]["final_error"] == reports["synthetic"]["final_error_before_corrections"]
    # The HTML report holds the DICOM views with their detections.
    html = (tmp_path / "dicom.html").read_text()
    assert html.count("data:image/png;base64,") == 2
