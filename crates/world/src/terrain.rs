//! Height-map terrain, as in the thesis's simulator (Ch. 5.1.1): a grayscale bitmap whose
//! gray level is altitude, and where ground steeper than "Max. Inclination Degree" is an
//! obstacle (App. A.1: "the obstacles for a robot can only be distinguished based on the
//! slope of the ground").
//!
//! Conventions:
//! - z = gray/255 · `height_scale` [m];
//! - one pixel is `metres_per_pixel` on the ground; the terrain covers
//!   `[0, w·mpp] × [0, h·mpp]` with the world origin at its lower-left corner;
//! - the image's pixel (0, 0) is its top-left, which maps to the *top* of the world
//!   (y = h·mpp): rows are flipped so that +y is up, as the image looks on screen.
//! - cell (i, j) (column i, row j counted from the bottom) covers
//!   `[i·mpp, (i+1)·mpp) × [j·mpp, (j+1)·mpp)`.

use std::path::Path;

use crate::error::WorldError;

/// A height map with its slope-obstacle cells.
#[derive(Debug, Clone, PartialEq)]
pub struct Terrain {
    width: usize,
    height: usize,
    metres_per_pixel: f64,
    /// Heights [m], row-major, row 0 at the bottom (y = 0).
    z: Vec<f64>,
}

impl Terrain {
    /// Load a grayscale PNG or BMP (colour images are converted to luma). The error names
    /// the path when the file is missing or cannot be decoded.
    pub fn load(
        path: &Path,
        metres_per_pixel: f64,
        height_scale: f64,
    ) -> Result<Terrain, WorldError> {
        let err = |message: String| WorldError::Terrain {
            path: path.to_path_buf(),
            message,
        };
        if !path.is_file() {
            return Err(err(if path.exists() {
                "is not a file".into()
            } else {
                "does not exist".into()
            }));
        }
        let img = image::open(path).map_err(|e| err(format!("cannot be decoded: {e}")))?;
        let gray = img.to_luma8();
        let (w, h) = gray.dimensions();
        Terrain::from_gray(
            w as usize,
            h as usize,
            gray.as_raw(),
            metres_per_pixel,
            height_scale,
        )
        .map_err(|e| match e {
            WorldError::Config(m) => err(m),
            other => other,
        })
    }

    /// A terrain from gray levels in image order (row 0 = top row), `width·height` bytes.
    pub fn from_gray(
        width: usize,
        height: usize,
        gray: &[u8],
        metres_per_pixel: f64,
        height_scale: f64,
    ) -> Result<Terrain, WorldError> {
        if width == 0 || height == 0 || gray.len() != width * height {
            return Err(WorldError::Config(format!(
                "terrain of {width}×{height} pixels needs {} gray values, got {}",
                width * height,
                gray.len()
            )));
        }
        if !(metres_per_pixel.is_finite() && metres_per_pixel > 0.0) {
            return Err(WorldError::Config(format!(
                "metres_per_pixel must be > 0, got {metres_per_pixel}"
            )));
        }
        if !(height_scale.is_finite() && height_scale >= 0.0) {
            return Err(WorldError::Config(format!(
                "height_scale must be >= 0, got {height_scale}"
            )));
        }
        let mut z = vec![0.0; width * height];
        for j in 0..height {
            let row = height - 1 - j; // flip: image top row is the world's top
            for i in 0..width {
                z[j * width + i] = f64::from(gray[row * width + i]) / 255.0 * height_scale;
            }
        }
        Ok(Terrain {
            width,
            height,
            metres_per_pixel,
            z,
        })
    }

    /// Width in cells (pixels).
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in cells (pixels).
    pub fn height(&self) -> usize {
        self.height
    }

    /// Ground size of one cell [m].
    pub fn metres_per_pixel(&self) -> f64 {
        self.metres_per_pixel
    }

    /// Height of cell (i, j), j counted from the bottom.
    pub fn cell_z(&self, i: usize, j: usize) -> f64 {
        self.z[j * self.width + i]
    }

    /// The cell holding world point `p`, if the terrain covers it.
    pub fn cell_of(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        let i = (p[0] / self.metres_per_pixel).floor();
        let j = (p[1] / self.metres_per_pixel).floor();
        if i >= 0.0 && j >= 0.0 && (i as usize) < self.width && (j as usize) < self.height {
            Some((i as usize, j as usize))
        } else {
            None
        }
    }

    /// Ground height at `p` [m]: the height of the cell holding it (the robot's z of
    /// Ch. 5.1.1 b); 0 outside the terrain.
    pub fn height_at(&self, p: [f64; 2]) -> f64 {
        self.cell_of(p).map_or(0.0, |(i, j)| self.cell_z(i, j))
    }

    /// |∇z| of cell (i, j) by central differences, one-sided at the edges.
    pub fn gradient(&self, i: usize, j: usize) -> f64 {
        let d = self.metres_per_pixel;
        let diff = |lo: usize, hi: usize, get: &dyn Fn(usize) -> f64| {
            (get(hi) - get(lo)) / (d * (hi - lo) as f64)
        };
        let gx = if self.width < 2 {
            0.0
        } else {
            let (lo, hi) = (i.saturating_sub(1), (i + 1).min(self.width - 1));
            diff(lo, hi, &|c| self.cell_z(c, j))
        };
        let gy = if self.height < 2 {
            0.0
        } else {
            let (lo, hi) = (j.saturating_sub(1), (j + 1).min(self.height - 1));
            diff(lo, hi, &|r| self.cell_z(i, r))
        };
        gx.hypot(gy)
    }

    /// Level the cells whose centre lies in `region` (`[xmin, ymin, xmax, ymax]`, m) to
    /// the lowest height among them (a collapsed hill becomes flat ground). Returns the
    /// number of cells changed.
    pub fn flatten(&mut self, region: [f64; 4]) -> usize {
        let d = self.metres_per_pixel;
        let inside = |i: usize, j: usize| {
            let (x, y) = ((i as f64 + 0.5) * d, (j as f64 + 0.5) * d);
            x >= region[0] && x <= region[2] && y >= region[1] && y <= region[3]
        };
        let mut level = f64::INFINITY;
        for j in 0..self.height {
            for i in 0..self.width {
                if inside(i, j) {
                    level = level.min(self.cell_z(i, j));
                }
            }
        }
        if !level.is_finite() {
            return 0;
        }
        let mut changed = 0;
        for j in 0..self.height {
            for i in 0..self.width {
                if inside(i, j) && self.z[j * self.width + i] != level {
                    self.z[j * self.width + i] = level;
                    changed += 1;
                }
            }
        }
        changed
    }

    /// Obstacle cells, row-major from the bottom: ground whose inclination atan(|∇z|)
    /// exceeds `max_inclination_deg` (Table 4 "Max. Inclination Degree").
    pub fn slope_obstacles(&self, max_inclination_deg: f64) -> Vec<bool> {
        let mut out = vec![false; self.width * self.height];
        for j in 0..self.height {
            for i in 0..self.width {
                out[j * self.width + i] =
                    self.gradient(i, j).atan().to_degrees() > max_inclination_deg;
            }
        }
        out
    }
}
