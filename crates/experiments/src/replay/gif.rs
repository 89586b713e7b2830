//! GIF writing for replays: one global palette (NeuQuant, trained on sample frames) plus a
//! transparent index, and frame differencing (each frame after the first holds only the
//! rectangle that changed, unchanged pixels transparent, disposal "keep").

use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// A GIF written frame by frame with one palette and frame differencing.
pub(super) struct GifWriter {
    path: PathBuf,
    size: (u32, u32),
    encoder: gif::Encoder<BufWriter<std::fs::File>>,
    lut: Vec<u8>,
    previous: Option<Vec<u8>>,
    frames: usize,
    duration_cs: u64,
}

/// The palette index left transparent (pixels equal to the previous frame's).
const TRANSPARENT: u8 = 255;

fn lut_index(r: u8, g: u8, b: u8) -> usize {
    ((r as usize >> 3) << 10) | ((g as usize >> 3) << 5) | (b as usize >> 3)
}

impl GifWriter {
    /// Opens `path`, with a palette trained on `samples` (RGB frames of `size`).
    pub(super) fn create(path: &Path, size: (u32, u32), samples: &[Vec<u8>]) -> Result<GifWriter> {
        let fail = |reason: String| Error::Plot {
            path: path.to_path_buf(),
            reason,
        };
        let (w, h) = (
            u16::try_from(size.0).map_err(|_| fail("too wide for a GIF".into()))?,
            u16::try_from(size.1).map_err(|_| fail("too tall for a GIF".into()))?,
        );
        let mut rgba = Vec::with_capacity(samples.iter().map(|s| s.len() / 3 * 4).sum());
        for s in samples {
            for p in s.chunks_exact(3) {
                rgba.extend_from_slice(&[p[0], p[1], p[2], 255]);
            }
        }
        let nq = color_quant::NeuQuant::new(10, 255, &rgba);
        let mut palette = nq.color_map_rgb();
        palette.resize(256 * 3, 0);
        let mut lut = vec![0u8; 1 << 15];
        for r in 0..32u8 {
            for g in 0..32u8 {
                for b in 0..32u8 {
                    let px = [r << 3 | 4, g << 3 | 4, b << 3 | 4, 255];
                    lut[lut_index(px[0], px[1], px[2])] = nq.index_of(&px).min(254) as u8;
                }
            }
        }
        if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
        }
        let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
        let mut encoder = gif::Encoder::new(BufWriter::new(file), w, h, &palette)
            .map_err(|e| fail(e.to_string()))?;
        encoder
            .set_repeat(gif::Repeat::Infinite)
            .map_err(|e| fail(e.to_string()))?;
        Ok(GifWriter {
            path: path.to_path_buf(),
            size,
            encoder,
            lut,
            previous: None,
            frames: 0,
            duration_cs: 0,
        })
    }

    pub(super) fn push(&mut self, rgb: &[u8], delay_cs: u16) -> Result<()> {
        let (w, h) = (self.size.0 as usize, self.size.1 as usize);
        let idx: Vec<u8> = rgb
            .chunks_exact(3)
            .map(|p| self.lut[lut_index(p[0], p[1], p[2])])
            .collect();
        let mut frame = gif::Frame {
            delay: delay_cs,
            dispose: gif::DisposalMethod::Keep,
            ..gif::Frame::default()
        };
        let sub: Vec<u8>;
        match &self.previous {
            None => {
                frame.width = w as u16;
                frame.height = h as u16;
                frame.buffer = std::borrow::Cow::Borrowed(&idx);
            }
            Some(prev) => {
                let (mut x0, mut y0, mut x1, mut y1) = (w, h, 0, 0);
                for y in 0..h {
                    let row = y * w;
                    for x in 0..w {
                        if idx[row + x] != prev[row + x] {
                            x0 = x0.min(x);
                            x1 = x1.max(x);
                            y0 = y0.min(y);
                            y1 = y1.max(y);
                        }
                    }
                }
                if x0 > x1 {
                    // Nothing changed: one transparent pixel.
                    (x0, y0, x1, y1) = (0, 0, 0, 0);
                    sub = vec![TRANSPARENT];
                } else {
                    let mut v = Vec::with_capacity((x1 - x0 + 1) * (y1 - y0 + 1));
                    for y in y0..=y1 {
                        for x in x0..=x1 {
                            let i = y * w + x;
                            v.push(if idx[i] == prev[i] {
                                TRANSPARENT
                            } else {
                                idx[i]
                            });
                        }
                    }
                    sub = v;
                }
                frame.left = x0 as u16;
                frame.top = y0 as u16;
                frame.width = (x1 - x0 + 1) as u16;
                frame.height = (y1 - y0 + 1) as u16;
                frame.transparent = Some(TRANSPARENT);
                frame.buffer = std::borrow::Cow::Borrowed(&sub);
            }
        }
        self.encoder.write_frame(&frame).map_err(|e| Error::Plot {
            path: self.path.clone(),
            reason: e.to_string(),
        })?;
        self.frames += 1;
        self.duration_cs += u64::from(delay_cs);
        self.previous = Some(idx);
        Ok(())
    }

    pub(super) fn finish(self) -> Result<(PathBuf, usize, u64)> {
        let path = self.path.clone();
        let mut w = self.encoder.into_inner().map_err(|e| Error::Plot {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        std::io::Write::flush(&mut w).map_err(|e| Error::io(&path, e))?;
        Ok((path, self.frames, self.duration_cs))
    }
}
