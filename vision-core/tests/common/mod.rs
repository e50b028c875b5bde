//! Synthetic textured images and warps shared by the integration tests.
#![allow(dead_code)]

/// Deterministic xorshift64* generator (no dev-dependency needed).
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Keys' cubic convolution kernel with parameter `a`. `a = -0.5` (Catmull-Rom) is the only
/// choice that reproduces linear (and quadratic) functions; OpenCV's `INTER_CUBIC` uses
/// `a = -0.75`, which moves a ramp sampled at fraction `t` by up to 0.047 px (at `t = 1/4`).
pub fn cubic_kernel(t: f64, a: f64) -> f64 {
    let t = t.abs();
    if t <= 1.0 {
        (a + 2.0) * t * t * t - (a + 3.0) * t * t + 1.0
    } else if t < 2.0 {
        a * t * t * t - 5.0 * a * t * t + 8.0 * a * t - 4.0 * a
    } else {
        0.0
    }
}

/// Catmull-Rom cubic kernel (a = -0.5), the usual "bicubic".
fn cubic(t: f64) -> f64 {
    cubic_kernel(t, -0.5)
}

/// Bicubic sample of a float image with clamped borders.
pub fn bicubic(img: &[f64], w: usize, h: usize, x: f64, y: f64) -> f64 {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let mut s = 0.0;
    for j in -1..=2i64 {
        let wy = cubic(fy - j as f64);
        let yy = (y0 as i64 + j).clamp(0, h as i64 - 1) as usize;
        for i in -1..=2i64 {
            let wx = cubic(fx - i as f64);
            let xx = (x0 as i64 + i).clamp(0, w as i64 - 1) as usize;
            s += wx * wy * img[yy * w + xx];
        }
    }
    s
}

/// A photo-like texture: value noise over four octaves (cells of 48, 24, 12 and 6 px, amplitude
/// halving), bicubically interpolated, stretched to 20..235. Returned as floats and as u8.
pub fn texture(w: usize, h: usize, seed: u64) -> Vec<f64> {
    let mut rng = Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1);
    let mut out = vec![0.0; w * h];
    let mut amp = 1.0;
    for cell in [48.0, 24.0, 12.0, 6.0] {
        let gw = (w as f64 / cell) as usize + 4;
        let gh = (h as f64 / cell) as usize + 4;
        let grid: Vec<f64> = (0..gw * gh).map(|_| rng.unit() * 2.0 - 1.0).collect();
        for y in 0..h {
            for x in 0..w {
                out[y * w + x] +=
                    amp * bicubic(&grid, gw, gh, x as f64 / cell + 1.0, y as f64 / cell + 1.0);
            }
        }
        amp *= 0.6;
    }
    let (lo, hi) = out
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    out.iter()
        .map(|&v| 20.0 + 215.0 * (v - lo) / (hi - lo))
        .collect()
}

pub fn to_u8(img: &[f64]) -> Vec<u8> {
    img.iter()
        .map(|&v| v.round().clamp(0.0, 255.0) as u8)
        .collect()
}

/// A 2-D rigid (or similarity) warp `p' = R p + t` about the image centre.
#[derive(Clone, Copy)]
pub struct Warp {
    pub a: [[f64; 2]; 2],
    pub t: [f64; 2],
}

impl Warp {
    /// Rotation by `deg` about `(cx, cy)` followed by a shift.
    pub fn rigid(deg: f64, shift: [f64; 2], cx: f64, cy: f64) -> Self {
        let (s, c) = deg.to_radians().sin_cos();
        let a = [[c, -s], [s, c]];
        let t = [
            cx - (a[0][0] * cx + a[0][1] * cy) + shift[0],
            cy - (a[1][0] * cx + a[1][1] * cy) + shift[1],
        ];
        Self { a, t }
    }
    pub fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        [
            self.a[0][0] * p[0] + self.a[0][1] * p[1] + self.t[0],
            self.a[1][0] * p[0] + self.a[1][1] * p[1] + self.t[1],
        ]
    }
    pub fn inverse(&self) -> Self {
        let [[a, b], [c, d]] = self.a;
        let det = a * d - b * c;
        let ia = [[d / det, -b / det], [-c / det, a / det]];
        let t = [
            -(ia[0][0] * self.t[0] + ia[0][1] * self.t[1]),
            -(ia[1][0] * self.t[0] + ia[1][1] * self.t[1]),
        ];
        Self { a: ia, t }
    }
}

/// `B(x) = A(W⁻¹ x)`, bicubic: a point at `p` in A appears at `W p` in B.
pub fn warp_image(img: &[f64], w: usize, h: usize, warp: &Warp) -> Vec<f64> {
    let inv = warp.inverse();
    let mut out = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            let [sx, sy] = inv.apply([x as f64, y as f64]);
            out[y * w + x] = bicubic(img, w, h, sx, sy);
        }
    }
    out
}

/// Median and 95th percentile of `v` (sorted in place).
pub fn median_p95(v: &mut [f64]) -> (f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    (q(0.5), q(0.95))
}

/// Kernel parameter of OpenCV's `INTER_CUBIC`, which `ValueNoise` upsamples its grids with.
pub const OPENCV_CUBIC_A: f64 = -0.75;

/// The texture of `benches/peers/klt_opencv.py`'s `synthetic_pair` as a function of continuous
/// coordinates: value noise over four octaves (cells of 48, 24, 12 and 6 px, amplitude × 0.6 per
/// octave), each grid upsampled as `cv2.resize(.., INTER_CUBIC)` does (pixel centres at
/// `(x + 0.5) / cell - 0.5`, kernel `a = -0.75`, clamped borders) and cropped by one cell.
///
/// A warped frame is rendered by sampling this function at the warped coordinates
/// ([`ValueNoise::render`]), so its ground truth is exact: resampling the first frame instead
/// adds the resampling kernel's own error to the "truth".
pub struct ValueNoise {
    /// `(cell, grid width, grid height, grid values)` per octave.
    octaves: Vec<(f64, usize, usize, Vec<f64>)>,
}

impl ValueNoise {
    /// The noise of a `w × h` frame, grids drawn from a seeded generator.
    pub fn new(w: usize, h: usize, seed: u64) -> Self {
        let mut rng = Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1);
        let octaves = [48usize, 24, 12, 6]
            .iter()
            .map(|&cell| {
                let (gw, gh) = (w / cell + 4, h / cell + 4);
                let grid = (0..gw * gh).map(|_| rng.unit() * 2.0 - 1.0).collect();
                (cell as f64, gw, gh, grid)
            })
            .collect();
        Self { octaves }
    }

    /// The noise at `(x, y)` (pixel coordinates of the frame).
    pub fn at(&self, x: f64, y: f64) -> f64 {
        let mut v = 0.0;
        let mut amp = 1.0;
        for (cell, gw, gh, grid) in &self.octaves {
            let sx = (x + cell + 0.5) / cell - 0.5;
            let sy = (y + cell + 0.5) / cell - 0.5;
            let (x0, y0) = (sx.floor(), sy.floor());
            let (fx, fy) = (sx - x0, sy - y0);
            let mut s = 0.0;
            for j in -1..=2i64 {
                let wy = cubic_kernel(fy - j as f64, OPENCV_CUBIC_A);
                let yy = (y0 as i64 + j).clamp(0, *gh as i64 - 1) as usize;
                for i in -1..=2i64 {
                    let wx = cubic_kernel(fx - i as f64, OPENCV_CUBIC_A);
                    let xx = (x0 as i64 + i).clamp(0, *gw as i64 - 1) as usize;
                    s += wx * wy * grid[yy * gw + xx];
                }
            }
            v += amp * s;
            amp *= 0.6;
        }
        v
    }

    /// Frames A and B = A warped by `warp` (`B(x) = A(W⁻¹ x)`), both sampled from the noise and
    /// stretched to 20..235 by A's range, as the peer script does.
    pub fn render_pair(&self, w: usize, h: usize, warp: &Warp) -> (Vec<f64>, Vec<f64>) {
        let inv = warp.inverse();
        let mut a = vec![0.0; w * h];
        let mut b = vec![0.0; w * h];
        for y in 0..h {
            for x in 0..w {
                a[y * w + x] = self.at(x as f64, y as f64);
                let [sx, sy] = inv.apply([x as f64, y as f64]);
                b[y * w + x] = self.at(sx, sy);
            }
        }
        let (lo, hi) = a
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), &v| (l.min(v), h.max(v)));
        let stretch = |v: &mut f64| *v = 20.0 + 215.0 * (*v - lo) / (hi - lo);
        a.iter_mut().for_each(stretch);
        b.iter_mut().for_each(stretch);
        (a, b)
    }
}
