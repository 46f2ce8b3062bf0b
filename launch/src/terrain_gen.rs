//! Deterministic grayscale height maps in the spirit of the thesis's bitmaps (which are
//! not available): `swarm-launch terrain indoor|outdoor OUT.png`.
//!
//! - **indoor** (Fig. 29, Sim 1.x): a 16 m × 12 m walled room at 0.1 m/pixel, the
//!   entrance a 1.6 m gap at the middle of the left wall, rubble heaps scattered inside
//!   and an island-like heap in the middle (x ∈ [7, 9], y ∈ [5, 7]) that Sim 1.3 levels.
//!   Gray 255 = 1 m (`height_scale = 1`): walls and heaps rise over 1–2 pixels, far
//!   steeper than 50°, so they are obstacles; the floor is 0.
//! - **outdoor** (Fig. 42, Sim 2.x): 50 m × 20 m at 0.25 m/pixel, gently rolling ground
//!   (well under 50°) with steep-sided hills: one in the middle of the way from the lower
//!   left to the upper right (the swarm splits around it) and two further on with a
//!   narrow pass (about 3 m) between them. Gray 255 = 3 m in the scenarios (`height_scale = 3`).
//!
//! The images are committed under `launch/scenarios/terrain/`; this code regenerates them
//! byte for byte (no randomness beyond a fixed integer hash).

use std::path::Path;

use anyhow::{bail, Context};

/// Which map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TerrainKind {
    /// Walled room with rubble, entrance at the middle of the left edge.
    Indoor,
    /// Rolling terrain with hills and a narrow pass.
    Outdoor,
}

/// A gray image, row 0 at the top.
#[derive(Debug, Clone, PartialEq)]
pub struct Gray {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<u8>,
}

/// A fixed integer hash → [0, 1).
fn hash01(a: u32, b: u32) -> f64 {
    let mut x = a.wrapping_mul(0x9E37_79B9) ^ b.wrapping_mul(0x85EB_CA6B) ^ 0x27d4_eb2d;
    x ^= x >> 15;
    x = x.wrapping_mul(0x2C1B_3C6D);
    x ^= x >> 12;
    x = x.wrapping_mul(0x297A_2D39);
    x ^= x >> 15;
    f64::from(x) / (f64::from(u32::MAX) + 1.0)
}

/// Build the height field `z(x, y)` ∈ [0, 1] (world metres, y up) into a gray image.
fn render(w: u32, h: u32, mpp: f64, z: impl Fn(f64, f64) -> f64) -> Gray {
    let mut pixels = Vec::with_capacity((w * h) as usize);
    for row in 0..h {
        let j = h - 1 - row; // image top row = world top
        for i in 0..w {
            let (x, y) = ((f64::from(i) + 0.5) * mpp, (f64::from(j) + 0.5) * mpp);
            pixels.push((z(x, y).clamp(0.0, 1.0) * 255.0).round() as u8);
        }
    }
    Gray {
        width: w,
        height: h,
        pixels,
    }
}

/// The indoor rubble room (see the module docs).
pub fn indoor() -> Gray {
    let (w, h, mpp) = (160, 120, 0.1);
    let (wx, wy) = (16.0, 12.0);
    // Rubble heaps: (cx, cy, half-width, half-height), fixed by the hash.
    let mut heaps: Vec<[f64; 4]> = Vec::new();
    let mut k = 0;
    while heaps.len() < 11 && k < 200 {
        let cx = 2.5 + hash01(k, 1) * 12.0;
        let cy = 1.2 + hash01(k, 2) * 9.6;
        let hw = 0.25 + hash01(k, 3) * 0.55;
        let hh = 0.25 + hash01(k, 4) * 0.55;
        k += 1;
        // Keep the entrance, the island and a margin along the walls clear.
        let near_entrance = cx < 4.0 && (cy - 6.0).abs() < 2.5;
        let near_island = (cx - 8.0).abs() < 2.2 && (cy - 6.0).abs() < 2.2;
        let near_wall = cx - hw < 1.0 || cx + hw > wx - 1.0 || cy - hh < 1.0 || cy + hh > wy - 1.0;
        let near_other = heaps
            .iter()
            .any(|o| (o[0] - cx).abs() < o[2] + hw + 1.2 && (o[1] - cy).abs() < o[3] + hh + 1.2);
        if !(near_entrance || near_island || near_wall || near_other) {
            heaps.push([cx, cy, hw, hh]);
        }
    }
    render(w, h, mpp, |x, y| {
        let wall = 0.25;
        let in_entrance = x < wall + 0.01 && (y - 6.0).abs() < 0.8;
        if (x < wall || x > wx - wall || y < wall || y > wy - wall) && !in_entrance {
            return 1.0;
        }
        // The island: a rounded heap 2 m across.
        let r = ((x - 8.0).powi(2) + (y - 6.0).powi(2)).sqrt();
        if r < 1.0 {
            return 0.9;
        }
        for (n, hp) in heaps.iter().enumerate() {
            if (x - hp[0]).abs() < hp[2] && (y - hp[1]).abs() < hp[3] {
                return 0.6 + 0.4 * hash01(n as u32, 9);
            }
        }
        0.0
    })
}

/// The outdoor hills (see the module docs).
pub fn outdoor() -> Gray {
    let (w, h, mpp) = (200, 80, 0.25);
    // Steep-sided hills: (cx, cy, radius, height fraction).
    let hills = [
        [20.0, 9.0, 3.2, 0.8],  // splits the flow
        [34.0, 15.5, 3.6, 0.9], // the pass lies between these two …
        [36.5, 4.0, 3.4, 0.85], // … at about (35.3, 9.6), about 3 m wide
        [8.0, 16.0, 2.2, 0.6],
        [46.0, 5.0, 2.0, 0.6],
    ];
    render(w, h, mpp, |x, y| {
        // Rolling ground: at most ~0.25 m over 10 m, a few degrees of slope.
        let mut z = 0.012 * (1.0 + (x / 7.0).sin() * (y / 5.0).cos());
        for hl in &hills {
            let r = ((x - hl[0]).powi(2) + (y - hl[1]).powi(2)).sqrt();
            // Logistic flank 0.25 m wide: slopes of tens of metres per metre.
            z += hl[3] / (1.0 + ((r - hl[2]) / 0.25).exp());
        }
        z
    })
}

/// Generate `kind` into `out` (PNG or BMP by the extension).
pub fn write(kind: TerrainKind, out: &Path) -> anyhow::Result<Gray> {
    let g = match kind {
        TerrainKind::Indoor => indoor(),
        TerrainKind::Outdoor => outdoor(),
    };
    let ext = out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    if !matches!(ext.as_deref(), Some("png" | "bmp")) {
        bail!(
            "{}: the terrain image must end in .png or .bmp",
            out.display()
        );
    }
    image::save_buffer(
        out,
        &g.pixels,
        g.width,
        g.height,
        image::ExtendedColorType::L8,
    )
    .with_context(|| format!("writing {}", out.display()))?;
    Ok(g)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_are_deterministic_and_the_entrance_is_open() {
        assert_eq!(indoor(), indoor());
        assert_eq!(outdoor(), outdoor());
        let g = indoor();
        let at = |x: f64, y: f64| {
            let (i, j) = ((x / 0.1) as u32, (y / 0.1) as u32);
            g.pixels[((g.height - 1 - j) * g.width + i) as usize]
        };
        assert_eq!(at(0.05, 6.0), 0, "entrance");
        assert_eq!(at(0.05, 3.0), 255, "left wall");
        assert!(at(8.0, 6.0) > 200, "island");
        assert_eq!(at(2.0, 6.0), 0, "inside the entrance");
    }
}
