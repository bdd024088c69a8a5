"""The detector's ellipse fit and thinning against scikit-image on the same data: EllipseModel on
the coin outline that robossis traced, and skeletonize on bone masks from rendered images."""
import json
import subprocess

import numpy as np
import pytest
from PIL import Image
from skimage.measure import EllipseModel
from skimage.morphology import skeletonize
from scipy import ndimage


@pytest.fixture(scope="module")
def views(tmp_path_factory, robossis_bin):
    out = tmp_path_factory.mktemp("views")
    subprocess.run([str(robossis_bin), "xray", "render", "--out", str(out)], check=True, capture_output=True)
    return out


@pytest.fixture(scope="module")
def plain_views(tmp_path_factory, robossis_bin):
    """Views of the idealized cylinder without pins: the thinning is compared on plain shafts."""
    out = tmp_path_factory.mktemp("plain")
    scenario = out / "plain.toml"
    scenario.write_text('# plain shafts\n[femur]\nshape = "cylinder"\n[pins]\nin_view = false\n[plan]\nrotation_from = "clinical"\n')
    subprocess.run([str(robossis_bin), "xray", "render", str(scenario), "--out", str(out)], check=True, capture_output=True)
    return out


def detect(robossis_bin, image):
    done = subprocess.run([str(robossis_bin), "xray", "detect", str(image), "--json", "-"], check=True, capture_output=True, text=True)
    return json.loads(done.stdout)


@pytest.mark.parametrize("view", ["view1.png", "view2.png"])
def test_ellipse_fit_agrees_with_scikit_image(views, robossis_bin, view):
    d = detect(robossis_bin, views / view)
    points = np.array(d["marker"]["outline_px"])
    assert len(points) >= 90
    model = EllipseModel.from_estimate(points)
    assert model
    (xc, yc), (a, b), theta = model.center, model.axis_lengths, model.theta
    major, minor = 2 * max(a, b), 2 * min(a, b)
    m = d["marker"]
    # Both are direct least-squares fits of the same points: they must agree closely.
    assert abs(m["centre_px"][0] - xc) < 0.01 and abs(m["centre_px"][1] - yc) < 0.01
    assert abs(m["major_px"] - major) < 0.01 * 1e-2 * major + 0.01
    assert abs(m["minor_px"] - minor) < 0.01 * 1e-2 * minor + 0.01
    # The paper's angle from either fit is the same to 0.01 degree.
    assert abs(np.degrees(np.arccos(minor / major)) - d["theta_paper_deg"]) < 0.01


def bone_mask(image_path):
    """A bone mask by a simple, independent recipe: attenuation minus a wide median background."""
    im = np.asarray(Image.open(image_path)).astype(float)
    inside = im > 0
    att = np.where(inside, -np.log(np.maximum(im, 1) / 65535.0), 0)
    small = att[::4, ::4]
    background = ndimage.grey_opening(small, size=(41, 41))
    mask = (small - background > 0.15) & inside[::4, ::4] & (small - background < 1.5)
    mask = ndimage.binary_opening(mask, iterations=1)
    labels, n = ndimage.label(mask)
    sizes = ndimage.sum(mask, labels, range(1, n + 1))
    keep = np.isin(labels, 1 + np.argsort(sizes)[-2:])
    return keep


def skeleton_of(robossis_bin, mask, tmp_path):
    src, dst = tmp_path / "mask.png", tmp_path / "skel.png"
    Image.fromarray((mask * 255).astype(np.uint8)).save(src)
    subprocess.run([str(robossis_bin), "xray", "skeleton", str(src), "--out", str(dst)], check=True, capture_output=True)
    return np.asarray(Image.open(dst)) > 0


def agreement(a, b):
    """Share of a's pixels within 1.5 px of b's."""
    distance = ndimage.distance_transform_edt(~b)
    return float((distance[a] <= 1.5).mean())


def test_synthetic_shapes_thin_like_scikit_image(robossis_bin, tmp_path):
    mask = np.zeros((120, 200), bool)
    mask[20:35, 10:190] = True  # a horizontal bar
    yy, xx = np.mgrid[:120, :200]
    mask |= np.abs((yy - 60) - 0.4 * (xx - 100)) < 6  # a slanted bar
    ours = skeleton_of(robossis_bin, mask, tmp_path)
    theirs = skeletonize(mask)
    assert ours.sum() > 200
    assert agreement(ours, theirs) > 0.95 and agreement(theirs, ours) > 0.9


def line_through(points):
    """Total-least-squares line: centroid and unit direction."""
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c)
    return c, vt[0]


@pytest.mark.parametrize("view", ["view1.png", "view2.png"])
def test_bone_skeletons_agree_with_scikit_image(plain_views, robossis_bin, tmp_path, view):
    mask = bone_mask(plain_views / view)
    assert mask.sum() > 500
    ours = skeleton_of(robossis_bin, mask, tmp_path)
    theirs = skeletonize(mask)
    # Every pixel of ours lies on theirs (theirs adds spurs at the cut ends' corners) ...
    assert agreement(ours, theirs) > 0.98
    # ... and the centrelines fitted through them agree: the fragments may touch in projection
    # and form one component, so compare the lines through either skeleton in the component's
    # upper and lower parts (10-35 % and 65-90 % of its rows, as the detector splits it and away
    # from the spurs at the ends) to one pixel over the window's length and 0.5 px across.
    labels, n = ndimage.label(mask)
    for k in range(1, n + 1):
        part = labels == k
        rows = np.nonzero(part.any(axis=1))[0]
        for window in ([10, 35], [65, 90]):
            low, high = np.percentile(rows, window)
            lines = []
            for skel in (ours, theirs):
                ys, xs = np.nonzero(skel & part)
                keep = (ys > low) & (ys < high)
                lines.append(line_through(np.column_stack([xs[keep], ys[keep]]).astype(float)))
            (c1, d1), (c2, d2) = lines
            angle = np.degrees(np.arccos(min(1.0, abs(float(d1 @ d2)))))
            offset = abs(float(d1[0] * (c2 - c1)[1] - d1[1] * (c2 - c1)[0]))
            one_pixel = np.degrees(np.arctan(1.0 / (high - low)))
            assert angle < one_pixel and offset < 0.5, (window, angle, one_pixel, offset)
