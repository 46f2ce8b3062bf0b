//! GIF output with one global palette and frames that hold only what changed.
//!
//! Every colour the animation draws is known in advance (the world's shades, the overlay
//! colours, text grays), so a single global palette holds them exactly: no per-frame
//! quantisation, no dithering noise, no palette flicker. Each frame after the first is
//! the bounding box of the pixels that changed, the unchanged ones transparent, kept
//! over the previous frame (`DisposalMethod::Keep`): a swarm that moves across a still
//! map then costs bytes only where it moves.

use std::collections::HashMap;
use std::io::Write;

use anyhow::Context;
use gif::{DisposalMethod, Encoder, Frame, Repeat};

/// Palette index that frames use for "unchanged".
const TRANSPARENT: u8 = 255;

/// Up to 255 colours (index 255 is transparency) and the nearest-colour lookup.
#[derive(Debug)]
pub struct Palette {
    colors: Vec<[u8; 3]>,
    cache: HashMap<[u8; 3], u8>,
}

impl Palette {
    /// `fixed` colours first, then the most frequent colours of `image` while there is
    /// room; a colour left out is drawn as its nearest neighbour.
    pub fn new(fixed: &[[u8; 3]], image: &[[u8; 3]]) -> Palette {
        let mut colors: Vec<[u8; 3]> = Vec::with_capacity(255);
        for c in fixed {
            if !colors.contains(c) && colors.len() < 255 {
                colors.push(*c);
            }
        }
        let mut counts: HashMap<[u8; 3], usize> = HashMap::new();
        for c in image {
            *counts.entry(*c).or_default() += 1;
        }
        let mut by_count: Vec<([u8; 3], usize)> = counts.into_iter().collect();
        // Ties by colour, so the palette does not depend on hash order.
        by_count.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        for (c, _) in by_count {
            if colors.len() >= 255 {
                break;
            }
            if !colors.contains(&c) {
                colors.push(c);
            }
        }
        let cache = colors
            .iter()
            .enumerate()
            .map(|(i, c)| (*c, i as u8))
            .collect();
        Palette { colors, cache }
    }

    /// Index of `c`, or of its nearest colour.
    pub fn index(&mut self, c: [u8; 3]) -> u8 {
        if let Some(&i) = self.cache.get(&c) {
            return i;
        }
        let d = |p: &[u8; 3]| -> i32 {
            (0..3)
                .map(|k| (i32::from(p[k]) - i32::from(c[k])).pow(2))
                .sum()
        };
        let i = (0..self.colors.len())
            .min_by_key(|&i| d(&self.colors[i]))
            .unwrap_or(0) as u8;
        self.cache.insert(c, i);
        i
    }

    /// The GIF's global colour table: 256 entries, the last one transparency's.
    fn table(&self) -> Vec<u8> {
        let mut t: Vec<u8> = self.colors.iter().flatten().copied().collect();
        t.resize(256 * 3, 0);
        t
    }
}

/// A GIF being written frame by frame.
pub struct GifWriter<W: Write> {
    encoder: Encoder<W>,
    width: u16,
    height: u16,
    /// What the viewer shows after the last frame written (palette indices).
    shown: Option<Vec<u8>>,
    /// The last frame is held back to give it the end delay.
    held: Option<Frame<'static>>,
    pub frames: usize,
}

impl<W: Write> std::fmt::Debug for GifWriter<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GifWriter")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("frames", &self.frames)
            .finish()
    }
}

impl<W: Write> GifWriter<W> {
    /// A looping GIF of `width × height` pixels with `palette` as its colour table.
    pub fn new(out: W, width: u16, height: u16, palette: &Palette) -> anyhow::Result<Self> {
        let mut encoder =
            Encoder::new(out, width, height, &palette.table()).context("starting the GIF")?;
        encoder
            .set_repeat(Repeat::Infinite)
            .context("writing the GIF")?;
        Ok(GifWriter {
            encoder,
            width,
            height,
            shown: None,
            held: None,
            frames: 0,
        })
    }

    /// Add a frame of palette indices (`width·height`, row-major), shown for `delay`
    /// hundredths of a second.
    pub fn push(&mut self, indices: Vec<u8>, delay: u16) -> anyhow::Result<()> {
        let (w, h) = (usize::from(self.width), usize::from(self.height));
        debug_assert_eq!(indices.len(), w * h);
        let frame = match &self.shown {
            None => Frame {
                delay,
                width: self.width,
                height: self.height,
                buffer: indices.clone().into(),
                ..Frame::default()
            },
            Some(prev) => {
                let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
                for y in 0..h {
                    let row = y * w;
                    for x in 0..w {
                        if indices[row + x] != prev[row + x] {
                            x0 = x0.min(x);
                            x1 = x1.max(x);
                            y0 = y0.min(y);
                            y1 = y1.max(y);
                        }
                    }
                }
                if x0 > x1 {
                    // Nothing moved: one transparent pixel keeps the frame and its time.
                    (x0, y0, x1, y1) = (0, 0, 0, 0);
                }
                let mut buf = Vec::with_capacity((x1 - x0 + 1) * (y1 - y0 + 1));
                for y in y0..=y1 {
                    for x in x0..=x1 {
                        let i = y * w + x;
                        buf.push(if indices[i] == prev[i] {
                            TRANSPARENT
                        } else {
                            indices[i]
                        });
                    }
                }
                // Within the u16 canvas by construction.
                Frame {
                    delay,
                    dispose: DisposalMethod::Keep,
                    transparent: Some(TRANSPARENT),
                    left: x0 as u16,
                    top: y0 as u16,
                    width: (x1 - x0 + 1) as u16,
                    height: (y1 - y0 + 1) as u16,
                    buffer: buf.into(),
                    ..Frame::default()
                }
            }
        };
        self.shown = Some(indices);
        if let Some(f) = self.held.replace(frame) {
            self.encoder.write_frame(&f).context("writing the GIF")?;
        }
        self.frames += 1;
        Ok(())
    }

    /// Write the last frame, shown for `end_delay`, and the trailer.
    pub fn finish(mut self, end_delay: u16) -> anyhow::Result<W> {
        if let Some(mut f) = self.held.take() {
            f.delay = f.delay.max(end_delay);
            self.encoder.write_frame(&f).context("writing the GIF")?;
        }
        self.encoder.into_inner().context("finishing the GIF")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn palette_keeps_fixed_colours_and_maps_the_rest_to_the_nearest() {
        let img = vec![[10, 10, 10], [10, 10, 10], [200, 200, 200]];
        let mut p = Palette::new(&[[255, 0, 0]], &img);
        assert_eq!(p.index([255, 0, 0]), 0);
        assert_eq!(p.index([10, 10, 10]), 1);
        assert_eq!(p.index([200, 200, 200]), 2);
        assert_eq!(p.index([190, 195, 200]), 2, "nearest");
        // More colours than fit: the frequent ones stay exact.
        let many: Vec<[u8; 3]> = (0..300u32)
            .flat_map(|i| {
                let c = [(i % 256) as u8, (i / 256) as u8, 7];
                std::iter::repeat_n(c, if i < 10 { 5 } else { 1 })
            })
            .collect();
        let mut p = Palette::new(&[], &many);
        assert_eq!(p.colors.len(), 255);
        for i in 0..10u8 {
            let k = usize::from(p.index([i, 0, 7]));
            assert_eq!(p.colors[k], [i, 0, 7]);
        }
    }
}
