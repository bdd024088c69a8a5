//! C-arm imaging: X-ray rendering, marker and shaft detection, two-view triangulation (filled by the imaging issue).
