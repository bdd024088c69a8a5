//! C-arm view geometry: the image sidecar's fields, the pose of a view in the marker frame, and
//! the exact pixel <-> ray mapping (cone-beam or parallel).
//!
//! Marker frame: origin at the coin's centre, coin in its X-Y plane, Y along the C-arm's
//! rotation axis. At view angle 0 the source is at `c + (0, 0, -SOD)`, the detector plane is
//! perpendicular to Z at `c + (0, 0, SID - SOD)`, detector `u` runs along +X and `v` along -Y;
//! at angle theta the rig is rotated about the axis through the isocentre `c` parallel to Y by
//! `Ry(theta)`. Pixel centres: column i, row j at `((i + 0.5 - pu) p, (j + 0.5 - pv) p)` mm along
//! (u, v) from the principal point. Continuous pixel coordinates here put pixel centres at
//! `i + 0.5`. SI units (m) inside the code; the sidecar is in mm.

use nalgebra::{Point3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

/// Cone-beam or parallel projection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Projection {
    /// Rays from a point source (a real C-arm).
    Perspective,
    /// Rays parallel to the central ray; the detector maps 1:1 to object millimetres.
    Parallel,
}

/// Where the hip is in the image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProximalSide {
    /// Towards row 0.
    Top,
    /// Towards the last row.
    Bottom,
}

/// The marker coin's size and mounting, as the sidecar gives it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MarkerSize {
    /// Coin diameter, mm.
    pub diameter_mm: f64,
    /// Coin thickness, mm.
    pub thickness_mm: f64,
    /// The coin's tilt about the marker's X axis, deg (0, the default: face-on at view angle 0).
    /// A coin mounted obliquely is seen obliquely in every view, the AP view included, and its
    /// outline's orientation then turns with the view angle's sign.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub tilt_deg: f64,
}

/// The largest coin tilt a view may state, deg: beyond it a view at 30 deg sees the coin
/// beyond the marker's reading limit.
pub const MAX_COIN_TILT_DEG: f64 = 45.0;

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl MarkerSize {
    /// The coin's face normal in the marker frame (unit): `Rx(tilt) z`.
    pub fn normal_in_marker(&self) -> Vector3<f64> {
        let (s, c) = self.tilt_deg.to_radians().sin_cos();
        Vector3::new(0.0, -s, c)
    }

    /// How obliquely a view at angle `theta_rad` sees the coin: the angle between its face
    /// normal and the central ray, rad (the view angle itself when the coin is not tilted).
    pub fn obliquity_rad(&self, theta_rad: f64) -> f64 {
        let w = Vector3::new(theta_rad.sin(), 0.0, theta_rad.cos());
        self.normal_in_marker().dot(&w).abs().min(1.0).acos()
    }
}

/// Standard uncertainty of a C-arm's own angle readout where the view states none, deg: a
/// mobile C-arm reads its orbital angle to about a degree.
pub const DEFAULT_READOUT_SIGMA_DEG: f64 = 1.0;

/// The largest readout uncertainty a view may state, deg: beyond it the report says nothing the
/// coin does not.
pub const MAX_READOUT_SIGMA_DEG: f64 = 20.0;

/// The geometry of one view as the image sidecar (`<image>.json`) states it: everything
/// detection may know about the C-arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewGeometry {
    /// `perspective` or `parallel`.
    pub projection: Projection,
    /// Source to detector, mm.
    pub source_to_detector_mm: f64,
    /// Source to isocentre, mm.
    pub source_to_isocenter_mm: f64,
    /// Detector pixel pitch, mm.
    pub pixel_pitch_mm: f64,
    /// Columns.
    pub width_px: u32,
    /// Rows.
    pub height_px: u32,
    /// Where the central ray meets the detector, pixels `[u, v]` (continuous coordinates).
    pub principal_point_px: [f64; 2],
    /// Diameter of the circular field at the detector, mm (absent: found in the image).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field_of_view_diameter_mm: Option<f64>,
    /// +1 or -1: the direction the C-arm turned (the marker tells the magnitude). Where the
    /// C-arm reports its angle, the report's sign wins near face-on.
    pub angle_sign: i8,
    /// The view angle as the C-arm itself reports it (its encoder readout, DICOM's
    /// PositionerPrimaryAngle), deg: a prior on the coin's reading with standard uncertainty
    /// `reported_angle_sigma_deg`. Absent: the coin alone gives the angle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reported_angle_deg: Option<f64>,
    /// Standard uncertainty of `reported_angle_deg`, deg (absent:
    /// [`DEFAULT_READOUT_SIGMA_DEG`], a mobile C-arm's readout).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reported_angle_sigma_deg: Option<f64>,
    /// The coin.
    pub marker: MarkerSize,
    /// Where the hip is.
    pub proximal_side: ProximalSide,
    /// Pixel meaning; only `transmission` (pixel = round(65535 I / I0)) is defined.
    pub intensity: String,
    /// Pixel-centre convention; only `i+0.5` is defined.
    pub pixel_center_convention: String,
}

impl ViewGeometry {
    /// The scenarios' default C-arm, for tests and examples: 1024 x 1024 pixels of 0.3 mm,
    /// 1000 mm source to detector and 650 mm to the isocentre, the default coin, no field
    /// given.
    pub fn example(projection: Projection) -> Self {
        Self {
            projection,
            source_to_detector_mm: 1000.0,
            source_to_isocenter_mm: 650.0,
            pixel_pitch_mm: 0.3,
            width_px: 1024,
            height_px: 1024,
            principal_point_px: [512.0, 512.0],
            field_of_view_diameter_mm: None,
            angle_sign: 1,
            reported_angle_deg: None,
            reported_angle_sigma_deg: None,
            marker: MarkerSize {
                diameter_mm: 24.26,
                thickness_mm: 1.75,
                tilt_deg: 0.0,
            },
            proximal_side: ProximalSide::Top,
            intensity: "transmission".into(),
            pixel_center_convention: "i+0.5".into(),
        }
    }

    /// Check the fields against what is allowed; `Err` names the field.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err((name.to_string(), format!("{v} must be a positive number")))
            }
        };
        positive("source_to_detector_mm", self.source_to_detector_mm)?;
        positive("source_to_isocenter_mm", self.source_to_isocenter_mm)?;
        positive("pixel_pitch_mm", self.pixel_pitch_mm)?;
        positive("marker.diameter_mm", self.marker.diameter_mm)?;
        if !(self.marker.tilt_deg.is_finite() && self.marker.tilt_deg.abs() <= MAX_COIN_TILT_DEG) {
            return Err((
                "marker.tilt_deg".into(),
                format!(
                    "{} must be within +-{MAX_COIN_TILT_DEG}",
                    self.marker.tilt_deg
                ),
            ));
        }
        if !(self.marker.thickness_mm.is_finite() && self.marker.thickness_mm >= 0.0) {
            return Err(("marker.thickness_mm".into(), "must be a number >= 0".into()));
        }
        if self.source_to_isocenter_mm >= self.source_to_detector_mm {
            return Err((
                "source_to_isocenter_mm".into(),
                format!(
                    "{} must be less than source_to_detector_mm ({})",
                    self.source_to_isocenter_mm, self.source_to_detector_mm
                ),
            ));
        }
        if self.width_px < 16
            || self.height_px < 16
            || self.width_px > 16384
            || self.height_px > 16384
        {
            return Err((
                "width_px/height_px".into(),
                "each must be 16 to 16384".into(),
            ));
        }
        if !self.principal_point_px.iter().all(|v| v.is_finite()) {
            return Err((
                "principal_point_px".into(),
                "must be two finite numbers".into(),
            ));
        }
        if let Some(d) = self.field_of_view_diameter_mm {
            positive("field_of_view_diameter_mm", d)?;
        }
        if self.angle_sign != 1 && self.angle_sign != -1 {
            return Err((
                "angle_sign".into(),
                format!("{} must be +1 or -1", self.angle_sign),
            ));
        }
        if let Some(a) = self.reported_angle_deg
            && !(a.is_finite() && a.abs() < 90.0)
        {
            return Err((
                "reported_angle_deg".into(),
                format!("{a} must be a number between -90 and 90 (exclusive)"),
            ));
        }
        if let Some(s) = self.reported_angle_sigma_deg
            && !(s.is_finite() && s > 0.0 && s <= MAX_READOUT_SIGMA_DEG)
        {
            return Err((
                "reported_angle_sigma_deg".into(),
                format!("{s} must be above 0 and at most {MAX_READOUT_SIGMA_DEG}"),
            ));
        }
        if self.intensity != "transmission" {
            return Err((
                "intensity".into(),
                format!("\"{}\": only \"transmission\" is supported", self.intensity),
            ));
        }
        if self.pixel_center_convention != "i+0.5" {
            return Err((
                "pixel_center_convention".into(),
                format!(
                    "\"{}\": only \"i+0.5\" is supported",
                    self.pixel_center_convention
                ),
            ));
        }
        Ok(())
    }

    /// The C-arm's reported angle and its standard uncertainty, rad, where the view gives one.
    pub fn reported_angle_rad(&self) -> Option<(f64, f64)> {
        self.reported_angle_deg.map(|a| {
            (
                a.to_radians(),
                self.reported_angle_sigma_deg
                    .unwrap_or(DEFAULT_READOUT_SIGMA_DEG)
                    .to_radians(),
            )
        })
    }

    /// The circular field's radius, px (the image's inscribed circle when the sidecar gives no
    /// field).
    pub fn field_radius_px(&self) -> f64 {
        self.field_of_view_diameter_mm.map_or_else(
            || 0.5 * f64::from(self.width_px.min(self.height_px)),
            |d| 0.5 * d / self.pixel_pitch_mm,
        )
    }

    /// Pixel pitch, m.
    pub fn pitch_m(&self) -> f64 {
        self.pixel_pitch_mm * 1e-3
    }

    /// Source to detector, m.
    pub fn sid_m(&self) -> f64 {
        self.source_to_detector_mm * 1e-3
    }

    /// Source to isocentre, m.
    pub fn sod_m(&self) -> f64 {
        self.source_to_isocenter_mm * 1e-3
    }

    /// Magnification at the isocentre (1 in parallel projection).
    pub fn magnification(&self) -> f64 {
        match self.projection {
            Projection::Perspective => self.source_to_detector_mm / self.source_to_isocenter_mm,
            Projection::Parallel => 1.0,
        }
    }
}

/// The pose of a view in the marker frame: source (or, in parallel projection, the isocentre)
/// and the detector's axes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ViewPose {
    /// Perspective: the source; parallel: the isocentre (the rays' reference point), m.
    pub origin_in_marker: Point3<f64>,
    /// Detector u axis, unit.
    pub u: Vector3<f64>,
    /// Detector v axis, unit.
    pub v: Vector3<f64>,
    /// Central-ray direction (source towards detector), unit.
    pub w: Vector3<f64>,
}

impl ViewPose {
    /// The C-arm at angle `theta_rad` about the axis through `isocenter_in_marker` parallel to Y.
    pub fn from_angle(
        geometry: &ViewGeometry,
        isocenter_in_marker: &Point3<f64>,
        theta_rad: f64,
    ) -> Self {
        let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), theta_rad);
        let origin = match geometry.projection {
            Projection::Perspective => {
                isocenter_in_marker + ry * Vector3::new(0.0, 0.0, -geometry.sod_m())
            }
            Projection::Parallel => *isocenter_in_marker,
        };
        Self {
            origin_in_marker: origin,
            u: ry * Vector3::x(),
            v: -Vector3::y(),
            w: ry * Vector3::z(),
        }
    }

    /// The ray through continuous pixel coordinates `(x, y)`: origin and unit direction, marker
    /// frame.
    pub fn ray(&self, geometry: &ViewGeometry, x: f64, y: f64) -> (Point3<f64>, Vector3<f64>) {
        let (o, d) = self.ray_to_detector(geometry, x, y);
        (o, d.normalize())
    }

    /// The ray through continuous pixel coordinates `(x, y)`: origin and the direction from it to
    /// the pixel on the detector (perspective; its length is the source-to-pixel distance, m),
    /// or the unit central-ray direction (parallel), marker frame.
    pub fn ray_to_detector(
        &self,
        geometry: &ViewGeometry,
        x: f64,
        y: f64,
    ) -> (Point3<f64>, Vector3<f64>) {
        let p = geometry.pitch_m();
        let a = (x - geometry.principal_point_px[0]) * p;
        let b = (y - geometry.principal_point_px[1]) * p;
        match geometry.projection {
            Projection::Perspective => (
                self.origin_in_marker,
                self.w * geometry.sid_m() + self.u * a + self.v * b,
            ),
            Projection::Parallel => {
                // Start well behind the object so that every body lies ahead of the ray.
                let o = self.origin_in_marker + self.u * a + self.v * b - self.w * 2.0;
                (o, self.w)
            }
        }
    }

    /// Continuous pixel coordinates of a point, or `None` behind the source.
    pub fn project(&self, geometry: &ViewGeometry, p_in_marker: &Point3<f64>) -> Option<[f64; 2]> {
        let d = p_in_marker - self.origin_in_marker;
        let pitch = geometry.pitch_m();
        let (a, b) = match geometry.projection {
            Projection::Perspective => {
                let z = d.dot(&self.w);
                if z <= 1e-9 {
                    return None;
                }
                let s = geometry.sid_m() / z;
                (d.dot(&self.u) * s, d.dot(&self.v) * s)
            }
            Projection::Parallel => (d.dot(&self.u), d.dot(&self.v)),
        };
        Some([
            geometry.principal_point_px[0] + a / pitch,
            geometry.principal_point_px[1] + b / pitch,
        ])
    }

    /// The source position for back-projection (perspective), or `None` in parallel.
    pub fn source(&self, geometry: &ViewGeometry) -> Option<Point3<f64>> {
        match geometry.projection {
            Projection::Perspective => Some(self.origin_in_marker),
            Projection::Parallel => None,
        }
    }
}
