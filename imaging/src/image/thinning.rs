//! Zhang-Suen thinning of a binary image to a one-pixel skeleton. Written here because imageproc
//! offers morphology and components but no thinning or skeleton.

/// A binary image, row-major, `true` = foreground.
#[derive(Debug, Clone, PartialEq)]
pub struct Binary {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Pixels, row-major.
    pub pixels: Vec<bool>,
}

impl Binary {
    /// All background.
    pub fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            pixels: vec![false; width * height],
        }
    }

    /// Pixel, `false` outside.
    pub fn get(&self, x: isize, y: isize) -> bool {
        if x < 0 || y < 0 || x as usize >= self.width || y as usize >= self.height {
            return false;
        }
        self.pixels[y as usize * self.width + x as usize]
    }

    /// Foreground pixel coordinates `(x, y)`.
    pub fn points(&self) -> Vec<(usize, usize)> {
        self.pixels
            .iter()
            .enumerate()
            .filter(|(_, v)| **v)
            .map(|(k, _)| (k % self.width, k / self.width))
            .collect()
    }
}

/// Thin `image` in place (Zhang and Suen 1984): repeated two-subiteration deletion of boundary
/// pixels that keep connectivity, until nothing changes.
pub fn thin(image: &mut Binary) {
    let (w, h) = (image.width as isize, image.height as isize);
    let mut changed = true;
    let mut delete = Vec::new();
    while changed {
        changed = false;
        for pass in 0..2 {
            delete.clear();
            for y in 0..h {
                for x in 0..w {
                    if !image.get(x, y) {
                        continue;
                    }
                    // Neighbours p2..p9, clockwise from north.
                    let p = [
                        image.get(x, y - 1),
                        image.get(x + 1, y - 1),
                        image.get(x + 1, y),
                        image.get(x + 1, y + 1),
                        image.get(x, y + 1),
                        image.get(x - 1, y + 1),
                        image.get(x - 1, y),
                        image.get(x - 1, y - 1),
                    ];
                    let count = p.iter().filter(|v| **v).count();
                    if !(2..=6).contains(&count) {
                        continue;
                    }
                    let transitions = (0..8).filter(|&k| !p[k] && p[(k + 1) % 8]).count();
                    if transitions != 1 {
                        continue;
                    }
                    let (p2, p4, p6, p8) = (p[0], p[2], p[4], p[6]);
                    let ok = if pass == 0 {
                        !(p4 && p6 && (p2 || p8))
                    } else {
                        !(p2 && p8 && (p4 || p6))
                    };
                    if ok {
                        delete.push((y * w + x) as usize);
                    }
                }
            }
            if !delete.is_empty() {
                changed = true;
                for &k in &delete {
                    image.pixels[k] = false;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thick_bar_thins_to_its_midline() {
        let mut b = Binary::new(60, 30);
        for y in 10..19 {
            for x in 5..55 {
                b.pixels[y * 60 + x] = true;
            }
        }
        thin(&mut b);
        let pts = b.points();
        assert!(pts.len() > 30, "{}", pts.len());
        // Away from the ends, one pixel per column, on the middle row.
        for x in 12..48 {
            let ys: Vec<_> = pts.iter().filter(|p| p.0 == x).map(|p| p.1).collect();
            assert_eq!(ys, vec![14], "column {x}");
        }
    }
}
