"""An image intensifier modelled independently of the project, for the distortion cross-check.

The project's renderer distorts with a polynomial pincushion and a turn growing as rho^2; here
the distortion comes from the intensifier's geometry instead, in a form neither the renderer
nor the calibration's polynomial has:

- pincushion: the input screen is a spherical cap of radius SCREEN_RADIUS_MM, convex towards
  the source and touching the flat detector plane at the apex; the electron optics carry the
  arc length along the screen to the output linearly, so a ray that would meet the flat plane
  at radius r is seen at the arc length from the apex to where it meets the sphere;
- S-distortion: a turn growing as rho^1.5 (TURN_POWER), TURN_DEG at the field's edge;
- both about a centre CENTRE_OFFSET_MM from the principal point.

The calibration grid shot is drawn here too (steel beads on the input face, exact chords at
4 x 4 sub-samples per seen pixel), and the project's calibration file (a polynomial map of the
lattice as seen, `imaging/src/calibrate/polynomial_map.rs`) is evaluated here from its coefficients, so
the comparison of the fitted correction with this truth is the project's numbers against
numbers it did not make.
"""
import numpy as np

SCREEN_RADIUS_MM = 400.0
TURN_DEG = 2.0
TURN_POWER = 1.5
CENTRE_OFFSET_MM = (4.0, -3.0)
STEEL_MU_PER_MM = 0.95  # DESIGN section 5, stainless steel at 60 keV
GRID_PITCH_MM = 10.0
BEAD_DIAMETER_MM = 2.0


class Intensifier:
    """Seen <-> ideal pixel maps of one view geometry (a sidecar's fields)."""

    def __init__(self, sidecar):
        self.sid = sidecar["source_to_detector_mm"]
        self.pitch = sidecar["pixel_pitch_mm"]
        self.principal = np.asarray(sidecar["principal_point_px"], dtype=float)
        self.radius_px = 0.5 * sidecar["field_of_view_diameter_mm"] / self.pitch
        self.centre = self.principal + np.asarray(CENTRE_OFFSET_MM) / self.pitch
        # The radial map, flat radius -> arc length (mm at the detector), tabulated finely.
        self.flat_mm = np.linspace(0.0, 1.6 * self.radius_px * self.pitch, 40001)
        self.arc_mm = self._arc(self.flat_mm)

    def _arc(self, r_mm):
        d, rs = self.sid, SCREEN_RADIUS_MM
        a = np.arctan(r_mm / d)
        # The nearer meeting of the ray from the source with the sphere centred at d + rs.
        t = (d + rs) * np.cos(a) - np.sqrt(np.maximum(rs**2 - ((d + rs) * np.sin(a)) ** 2, 0.0))
        x, z = t * np.sin(a), t * np.cos(a)
        return rs * np.arctan2(x, d + rs - z)

    def edge_pincushion(self):
        """Extra magnification at the field's edge (a share)."""
        r = self.radius_px * self.pitch
        return float(np.interp(r, self.flat_mm, self.arc_mm) / r - 1.0)

    def _turn(self, rho_ideal):
        return np.radians(TURN_DEG) * rho_ideal**TURN_POWER

    def seen_from_ideal(self, p):
        d = p - self.centre
        r = np.hypot(d[..., 0], d[..., 1])
        s = np.interp(r * self.pitch, self.flat_mm, self.arc_mm) / self.pitch
        m = np.where(r > 0, s / np.maximum(r, 1e-12), 1.0)
        c, sn = np.cos(self._turn(r / self.radius_px)), np.sin(self._turn(r / self.radius_px))
        # Counter-clockwise as seen, v down.
        x = m * (c * d[..., 0] + sn * d[..., 1])
        y = m * (-sn * d[..., 0] + c * d[..., 1])
        return np.stack([self.centre[0] + x, self.centre[1] + y], axis=-1)

    def ideal_from_seen(self, q):
        e = q - self.centre
        s = np.hypot(e[..., 0], e[..., 1])
        r = np.interp(s * self.pitch, self.arc_mm, self.flat_mm) / self.pitch
        back = np.where(s > 0, r / np.maximum(s, 1e-12), 1.0)
        turn = self._turn(r / self.radius_px)
        c, sn = np.cos(turn), np.sin(turn)
        x = back * (c * e[..., 0] - sn * e[..., 1])
        y = back * (sn * e[..., 0] + c * e[..., 1])
        return np.stack([self.centre[0] + x, self.centre[1] + y], axis=-1)

    def field(self, shape):
        j, i = np.mgrid[0 : shape[0], 0 : shape[1]]
        return (i + 0.5 - self.principal[0]) ** 2 + (j + 0.5 - self.principal[1]) ** 2 <= (
            self.radius_px**2
        )

    def warp(self, ideal, sub=2):
        """A noise-free ideal transmission image as the intensifier shows it: each seen pixel the
        mean of sub x sub samples, each read (bilinear) where the distortion took it from."""
        from scipy.ndimage import map_coordinates

        h, w = ideal.shape
        out = np.zeros_like(ideal)
        for j0 in range(0, h, 128):
            rows = min(128, h - j0)
            jj, ii = np.mgrid[0 : rows * sub, 0 : w * sub]
            q = np.stack([(ii + 0.5) / sub, j0 + (jj + 0.5) / sub], axis=-1)
            p = self.ideal_from_seen(q)
            v = map_coordinates(ideal, [p[..., 1] - 0.5, p[..., 0] - 0.5], order=1, mode="nearest")
            out[j0 : j0 + rows] = v.reshape(rows, sub, w, sub).mean(axis=(1, 3))
        return np.where(self.field(ideal.shape), out, 0.0)

    def grid_shot(self, shape, sub=4):
        """The noise-free transmission of the bead plate on the input face, seen."""
        h, w = shape
        out = np.zeros(shape)
        r2 = (0.5 * BEAD_DIAMETER_MM) ** 2
        for j0 in range(0, h, 64):
            rows = min(64, h - j0)
            jj, ii = np.mgrid[0 : rows * sub, 0 : w * sub]
            q = np.stack([(ii + 0.5) / sub, j0 + (jj + 0.5) / sub], axis=-1)
            p = self.ideal_from_seen(q)
            x = (p[..., 0] - self.principal[0]) * self.pitch
            y = (p[..., 1] - self.principal[1]) * self.pitch
            dx = x - GRID_PITCH_MM * np.round(x / GRID_PITCH_MM)
            dy = y - GRID_PITCH_MM * np.round(y / GRID_PITCH_MM)
            d2 = dx * dx + dy * dy
            chord = np.where(d2 < r2, 2.0 * np.sqrt(np.maximum(r2 - d2, 0.0)), 0.0)
            t = np.exp(-STEEL_MU_PER_MM * chord)
            out[j0 : j0 + rows] = t.reshape(rows, sub, w, sub).mean(axis=(1, 3))
        return np.where(self.field(shape), out, 0.0)


def _monomials(u, v, degree):
    return [u ** (d - py) * v**py for d in range(degree + 1) for py in range(d + 1)]


def fitted_ideal_from_seen(correction, q):
    """The project's fitted correction (a calibration file's `correction`) evaluated here:
    seen = P(lattice), ideal = A lattice + offset; inverted by Newton's method with a
    finite-difference Jacobian."""
    poly = correction["seen_from_lattice"]
    a, c = correction["similarity"]
    offset = np.asarray(correction["offset_px"])
    first, second = np.asarray(poly["first"]), np.asarray(poly["second"])

    def seen_of(p):
        dx, dy = p[..., 0] - offset[0], p[..., 1] - offset[1]
        s = a * a + c * c
        lx, ly = (a * dx + c * dy) / s, (-c * dx + a * dy) / s
        u = (lx - poly["centre"][0]) / poly["scale"]
        v = (ly - poly["centre"][1]) / poly["scale"]
        m = _monomials(u, v, poly["degree"])
        return np.stack([sum(k * t for k, t in zip(first, m)), sum(k * t for k, t in zip(second, m))], -1)

    p = q.astype(float).copy()
    h = 0.5
    for _ in range(20):
        f = seen_of(p) - q
        jx = (seen_of(p + [h, 0.0]) - seen_of(p - [h, 0.0])) / (2 * h)
        jy = (seen_of(p + [0.0, h]) - seen_of(p - [0.0, h])) / (2 * h)
        det = jx[..., 0] * jy[..., 1] - jy[..., 0] * jx[..., 1]
        step = np.stack(
            [
                (jy[..., 1] * f[..., 0] - jy[..., 0] * f[..., 1]) / det,
                (-jx[..., 1] * f[..., 0] + jx[..., 0] * f[..., 1]) / det,
            ],
            -1,
        )
        p -= step
        if np.abs(step).max() < 1e-9:
            break
    return p


def compare(fitted, truth):
    """The fitted ideal points against the true ones: the best similarity's scale (ppm) and
    turn (deg, counter-clockwise as seen), and the largest distance left after it (px)."""
    z = (fitted[:, 0] - fitted[:, 0].mean()) + 1j * (fitted[:, 1] - fitted[:, 1].mean())
    w = (truth[:, 0] - truth[:, 0].mean()) + 1j * (truth[:, 1] - truth[:, 1].mean())
    k = np.vdot(z, w) / np.vdot(z, z)
    left = np.abs(k * z - w).max()
    return float(left), float((abs(k) - 1.0) * 1e6), float(-np.degrees(np.angle(k)))
