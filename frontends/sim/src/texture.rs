//! Procedural textures with trackable corners, deterministic for a seed.
//!
//! Each texture maps surface coordinates `(u, v)` in metres to a colour in `[0, 1]³`. Lattice
//! values come from an integer hash of the cell and the seed, so the same seed gives the same
//! surface on every run and platform (the arithmetic is f32 with no platform intrinsics).

use std::sync::{Arc, OnceLock};

use crate::scene::{Rgb8, Texture};

/// Side of the value-noise lattice table; the noise repeats every this many cells (12.8 m for a
/// 5 cm cell), far beyond any tracking window.
const LATTICE_SIDE: usize = 128;

/// Contrast stretch of value noise about its mean 0.5.
const CONTRAST: f32 = 1.8;

/// Lattice values of all value noise, from a fixed hash: each texture and octave reads it at its
/// own seed-derived offset. A table lookup is ~3× cheaper per pixel than hashing four corners.
fn lattice() -> &'static [u8; LATTICE_SIDE * LATTICE_SIDE] {
    static TABLE: OnceLock<Box<[u8; LATTICE_SIDE * LATTICE_SIDE]>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = Box::new([0u8; LATTICE_SIDE * LATTICE_SIDE]);
        for (i, v) in t.iter_mut().enumerate() {
            let (x, y) = ((i % LATTICE_SIDE) as i32, (i / LATTICE_SIDE) as i32);
            *v = (hash3(x, y, 0x1a77_1ce5) >> 24) as u8;
        }
        t
    })
}

/// A texture prepared for sampling: colours in `[0, 1]`, scales inverted, seed fixed.
#[derive(Debug, Clone, PartialEq)]
pub struct TextureSampler {
    kind: Kind,
    seed: u32,
    /// Lattice offsets per noise octave, from the seed.
    offsets: [(i32, i32); 4],
    table: &'static [u8; LATTICE_SIDE * LATTICE_SIDE],
}

#[derive(Debug, Clone, PartialEq)]
enum Kind {
    Flat([f32; 3]),
    Checker([f32; 3], [f32; 3], f32),
    /// Colours, inverse cell, octaves, contrast gain over the octave weights.
    Noise([f32; 3], [f32; 3], f32, u8, f32),
    Blobs([f32; 3], [f32; 3], f32),
    Stripes(Vec<[f32; 3]>, f32),
    Image(ImageTexels),
}

/// Linear-scale texels of an image texture and its surface scale.
#[derive(Debug, Clone, PartialEq)]
struct ImageTexels {
    texels: Arc<[[f32; 3]]>,
    width: usize,
    height: usize,
    /// Texels per metre along u and v.
    scale: [f32; 2],
}

fn unit(c: Rgb8) -> [f32; 3] {
    [
        f32::from(c[0]) / 255.0,
        f32::from(c[1]) / 255.0,
        f32::from(c[2]) / 255.0,
    ]
}

/// A 32-bit integer hash (Murmur3 finaliser over a mixed key).
#[inline]
#[must_use]
pub fn hash3(x: i32, y: i32, seed: u32) -> u32 {
    let mut h = seed ^ 0x9e37_79b9;
    h ^= (x as u32).wrapping_mul(0x85eb_ca6b);
    h = h.rotate_left(13).wrapping_mul(5).wrapping_add(0xe654_6b64);
    h ^= (y as u32).wrapping_mul(0xc2b2_ae35);
    h ^= h >> 16;
    h = h.wrapping_mul(0x85eb_ca6b);
    h ^= h >> 13;
    h = h.wrapping_mul(0xc2b2_ae35);
    h ^ (h >> 16)
}

/// `floor` as an integer. `f32::floor` is a libm call on baseline x86-64 (no SSE4.1), and this
/// runs several times per pixel; texture coordinates stay far inside the `i32` range.
#[inline]
fn floor_i32(x: f32) -> i32 {
    let i = x as i32;
    if (i as f32) > x {
        i - 1
    } else {
        i
    }
}

#[inline]
fn lerp3(a: &[f32; 3], b: &[f32; 3], s: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * s,
        a[1] + (b[1] - a[1]) * s,
        a[2] + (b[2] - a[2]) * s,
    ]
}

impl TextureSampler {
    /// Prepares `texture` with `seed`.
    #[must_use]
    pub fn new(texture: &Texture, seed: u32) -> Self {
        // Validated scenes have positive scales; guard anyway so a bad value cannot divide by 0.
        let inv = |s: f64| if s > 0.0 { (1.0 / s) as f32 } else { 1.0 };
        let kind = match texture {
            Texture::Flat { color } => Kind::Flat(unit(*color)),
            Texture::Checker { a, b, cell_m } => Kind::Checker(unit(*a), unit(*b), inv(*cell_m)),
            Texture::Noise {
                a,
                b,
                cell_m,
                octaves,
            } => {
                let octaves = (*octaves).clamp(1, 4);
                // Octave weights 1, 1/2, 1/4, ... sum to 2 − 2^(1 − octaves).
                let norm = 2.0 - 2f32.powi(1 - i32::from(octaves));
                Kind::Noise(unit(*a), unit(*b), inv(*cell_m), octaves, CONTRAST / norm)
            }
            Texture::Blobs { a, b, cell_m } => Kind::Blobs(unit(*a), unit(*b), inv(*cell_m)),
            Texture::Stripes { colors, width_m } => {
                let mut c: Vec<[f32; 3]> = colors.iter().map(|c| unit(*c)).collect();
                if c.is_empty() {
                    c.push([0.5; 3]);
                }
                Kind::Stripes(c, inv(*width_m))
            }
            // The pixels come from [`TextureSampler::image`]; without them the surface is grey.
            Texture::Image { .. } => Kind::Flat([0.5; 3]),
        };
        let mut offsets = [(0, 0); 4];
        for (o, off) in offsets.iter_mut().enumerate() {
            let h = hash3(o as i32, 0x0c7a, seed);
            *off = ((h & 0xff) as i32, ((h >> 8) & 0xff) as i32);
        }
        Self {
            kind,
            seed,
            offsets,
            table: lattice(),
        }
    }

    /// An image texture: `pixels` row-major `width × height` (top row first) covering
    /// `size_m` of the surface (see [`Texture::Image`]); `None` for an empty image or a
    /// non-positive size.
    #[must_use]
    pub fn image(pixels: &[Rgb8], width: usize, height: usize, size_m: [f64; 2]) -> Option<Self> {
        if width == 0 || height == 0 || pixels.len() != width * height {
            return None;
        }
        if !(size_m[0] > 0.0 && size_m[1] > 0.0 && size_m.iter().all(|x| x.is_finite())) {
            return None;
        }
        let texels: Arc<[[f32; 3]]> = pixels.iter().map(|&p| unit(p)).collect();
        let mut s = Self::new(&Texture::Flat { color: [0; 3] }, 0);
        s.kind = Kind::Image(ImageTexels {
            texels,
            width,
            height,
            scale: [
                (width as f64 / size_m[0]) as f32,
                (height as f64 / size_m[1]) as f32,
            ],
        });
        Some(s)
    }

    /// True for a single-colour (textureless) surface.
    #[must_use]
    pub fn is_flat(&self) -> bool {
        matches!(self.kind, Kind::Flat(_))
    }

    /// Colour at surface coordinates `(u, v)` (m).
    #[inline]
    #[must_use]
    pub fn sample(&self, u: f32, v: f32) -> [f32; 3] {
        match &self.kind {
            Kind::Flat(c) => *c,
            Kind::Checker(a, b, inv) => {
                let i = floor_i32(u * inv);
                let j = floor_i32(v * inv);
                if (i + j) & 1 == 0 {
                    *a
                } else {
                    *b
                }
            }
            Kind::Noise(a, b, inv, octaves, gain) => {
                let mut sum = 0.0;
                let mut amp = 1.0;
                let mut f = *inv;
                for o in 0..usize::from(*octaves) {
                    sum += amp * self.value_noise(u * f, v * f, o);
                    amp *= 0.5;
                    f *= 2.03;
                }
                // Stretch the contrast about 0.5: a sum of octaves clusters around its mean.
                let s = (sum * gain + 0.5 * (1.0 - CONTRAST)).clamp(0.0, 1.0);
                lerp3(a, b, s)
            }
            Kind::Blobs(a, b, inv) => {
                let x = u * inv;
                let y = v * inv;
                let (ix, iy) = (floor_i32(x), floor_i32(y));
                let (fx, fy) = (ix as f32, iy as f32);
                // Three lattice values per cell (table lookups, not hashes): radius 0.15..0.4
                // of a cell, centre kept inside the cell so one cell suffices.
                const MASK: i32 = LATTICE_SIDE as i32 - 1;
                let (ox, oy) = self.offsets[0];
                let cell = |dx: i32| {
                    let i = (((iy.wrapping_add(oy) & MASK) as usize) * LATTICE_SIDE)
                        + ((ix.wrapping_add(ox + dx) & MASK) as usize);
                    f32::from(self.table[i & (LATTICE_SIDE * LATTICE_SIDE - 1)]) * (1.0 / 255.0)
                };
                // Columns 0, 37 and 71 cells apart are independent lattice values.
                let r = 0.15 + 0.25 * cell(0);
                let cx = r + (1.0 - 2.0 * r) * cell(37);
                let cy = r + (1.0 - 2.0 * r) * cell(71);
                let dx = x - fx - cx;
                let dy = y - fy - cy;
                if dx * dx + dy * dy < r * r {
                    *b
                } else {
                    *a
                }
            }
            Kind::Stripes(colors, inv) => {
                let i = i64::from(floor_i32(u * inv));
                let n = colors.len() as i64;
                colors[i.rem_euclid(n) as usize]
            }
            Kind::Image(img) => img.sample(u, v),
        }
    }

    #[inline]
    fn value_noise(&self, x: f32, y: f32, octave: usize) -> f32 {
        const MASK: i32 = LATTICE_SIDE as i32 - 1;
        let (ix, iy) = (floor_i32(x), floor_i32(y));
        let (tx, ty) = (x - ix as f32, y - iy as f32);
        let (ox, oy) = self.offsets[octave & 3];
        let x0 = (ix.wrapping_add(ox) & MASK) as usize;
        let x1 = (ix.wrapping_add(ox + 1) & MASK) as usize;
        let y0 = ((iy.wrapping_add(oy) & MASK) as usize) * LATTICE_SIDE;
        let y1 = ((iy.wrapping_add(oy + 1) & MASK) as usize) * LATTICE_SIDE;
        let t = self.table;
        let at = |i: usize| f32::from(t[i & (LATTICE_SIDE * LATTICE_SIDE - 1)]);
        // Smoothstep weights keep the noise C¹ while leaving strong gradients at the lattice.
        let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
        let a = at(y0 + x0) + (at(y0 + x1) - at(y0 + x0)) * sx;
        let b = at(y1 + x0) + (at(y1 + x1) - at(y1 + x0)) * sx;
        (a + (b - a) * sy) * (1.0 / 255.0)
    }
}

impl ImageTexels {
    /// Bilinear sample at surface `(u, v)`: image centre at the origin, +v towards the top row,
    /// repeated in both directions.
    #[inline]
    fn sample(&self, u: f32, v: f32) -> [f32; 3] {
        let (w, h) = (self.width as i64, self.height as i64);
        // Texel centres at half-integers of the image coordinates.
        let x = u * self.scale[0] + 0.5 * self.width as f32 - 0.5;
        let y = 0.5 * self.height as f32 - v * self.scale[1] - 0.5;
        let (ix, iy) = (floor_i32(x), floor_i32(y));
        let (fx, fy) = (x - ix as f32, y - iy as f32);
        let at = |i: i32, j: i32| {
            let (i, j) = (i64::from(i).rem_euclid(w), i64::from(j).rem_euclid(h));
            self.texels[(j * w + i) as usize]
        };
        let top = lerp3(&at(ix, iy), &at(ix + 1, iy), fx);
        let bottom = lerp3(&at(ix, iy + 1), &at(ix + 1, iy + 1), fx);
        lerp3(&top, &bottom, fy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all() -> Vec<Texture> {
        let a = [20, 30, 40];
        let b = [220, 200, 180];
        vec![
            Texture::Flat { color: a },
            Texture::Checker { a, b, cell_m: 0.03 },
            Texture::Noise {
                a,
                b,
                cell_m: 0.02,
                octaves: 3,
            },
            Texture::Blobs { a, b, cell_m: 0.04 },
            Texture::Stripes {
                colors: vec![a, b, [200, 30, 30]],
                width_m: 0.02,
            },
        ]
    }

    #[test]
    fn deterministic_for_a_seed_and_seed_dependent() {
        for tex in all() {
            let s1 = TextureSampler::new(&tex, 5);
            let s2 = TextureSampler::new(&tex, 5);
            let s3 = TextureSampler::new(&tex, 6);
            let mut differs = false;
            for k in 0..500 {
                let u = (k as f32) * 0.0137 - 2.0;
                let v = (k as f32) * 0.0071 + 1.0;
                assert_eq!(s1.sample(u, v), s2.sample(u, v));
                differs |= s1.sample(u, v) != s3.sample(u, v);
            }
            let seeded = matches!(tex, Texture::Noise { .. } | Texture::Blobs { .. });
            assert_eq!(differs, seeded, "{tex:?}");
        }
    }

    #[test]
    fn textured_surfaces_vary_flat_ones_do_not() {
        for tex in all() {
            let s = TextureSampler::new(&tex, 1);
            let mut min = f32::MAX;
            let mut max = f32::MIN;
            for i in 0..50 {
                for j in 0..50 {
                    let c = s.sample(i as f32 * 0.004, j as f32 * 0.004);
                    min = min.min(c[0]);
                    max = max.max(c[0]);
                }
            }
            if s.is_flat() {
                assert_eq!(min, max);
            } else {
                assert!(max - min > 0.3, "{tex:?}: {min}..{max}");
            }
        }
    }

    #[test]
    fn image_textures_hit_texel_centres_blend_between_and_repeat() {
        // 2×2 texels over 0.2 m × 0.2 m: top row red, green; bottom row blue, white.
        let px = [[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 255]];
        let t = TextureSampler::image(&px, 2, 2, [0.2, 0.2]).unwrap();
        let close = |a: [f32; 3], b: [f32; 3]| a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-6);
        assert!(close(t.sample(-0.05, 0.05), [1.0, 0.0, 0.0]));
        assert!(close(t.sample(0.05, 0.05), [0.0, 1.0, 0.0]));
        assert!(close(t.sample(-0.05, -0.05), [0.0, 0.0, 1.0]));
        assert!(close(t.sample(0.05, -0.05), [1.0, 1.0, 1.0]));
        // Half way between red and green.
        assert!(close(t.sample(0.0, 0.05), [0.5, 0.5, 0.0]));
        // One period (0.2 m) away in u and in v: the same texel.
        assert!(close(t.sample(0.15, 0.05), [1.0, 0.0, 0.0]));
        assert!(close(t.sample(-0.05, -0.35), [1.0, 0.0, 0.0]));
        assert!(!t.is_flat());
        // Degenerate images are refused.
        assert!(TextureSampler::image(&px, 3, 2, [0.2, 0.2]).is_none());
        assert!(TextureSampler::image(&px, 2, 2, [0.0, 0.2]).is_none());
        assert!(TextureSampler::image(&[], 0, 0, [0.2, 0.2]).is_none());
    }
}
