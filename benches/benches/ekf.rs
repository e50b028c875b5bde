//! Benches of `kinematics_core::ekf`: Joseph update, information-form batch update, predict.
//!
//! Sizes match the rigid-body filter (N = 12: pose and twist) with 3-D point measurements.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use kinematics_core::ekf::{Gaussian, PointMeasurement};
use nalgebra::{Matrix3, SMatrix, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

const N: usize = 12;
const POINTS: usize = 50;
const SEED: u64 = 0x00ec_f11e;

fn random_mat<const R: usize, const C: usize>(rng: &mut Pcg64, amp: f64) -> SMatrix<f64, R, C> {
    SMatrix::from_fn(|_, _| rng.random_range(-amp..amp))
}

fn random_spd<const D: usize>(rng: &mut Pcg64, amp: f64, floor: f64) -> SMatrix<f64, D, D> {
    let b: SMatrix<f64, D, D> = random_mat(rng, amp);
    b * b.transpose() + SMatrix::identity() * floor
}

fn prior(rng: &mut Pcg64) -> Gaussian<N> {
    // B Bᵀ + 0.1 I is positive definite by construction, so no `Gaussian::new` check is needed.
    Gaussian {
        mean: random_mat::<N, 1>(rng, 1.0),
        cov: random_spd(rng, 1.0, 0.1),
    }
}

fn bench_ekf(c: &mut Criterion) {
    let mut rng = Pcg64::seed_from_u64(SEED);
    let g0 = prior(&mut rng);

    let h: SMatrix<f64, 3, N> = random_mat(&mut rng, 1.0);
    let r: Matrix3<f64> = random_spd(&mut rng, 0.5, 0.01);
    let y: Vector3<f64> = random_mat(&mut rng, 1.0);
    c.bench_function("ekf/update_joseph_n12_m3", |b| {
        b.iter(|| {
            let mut g = black_box(g0);
            black_box(g.update_joseph(black_box(&y), black_box(&h), black_box(&r))).ok();
            g
        })
    });

    let points: Vec<PointMeasurement<N>> = (0..POINTS)
        .map(|_| PointMeasurement {
            innovation: random_mat(&mut rng, 1.0),
            jacobian: random_mat(&mut rng, 1.0),
            cov: random_spd(&mut rng, 0.5, 0.01),
        })
        .collect();
    c.bench_function("ekf/update_information_n12_50pts", |b| {
        b.iter(|| {
            let mut g = black_box(g0);
            black_box(g.update_information(black_box(&points).iter().copied())).ok();
            g
        })
    });

    let f: SMatrix<f64, N, N> = SMatrix::identity() + random_mat::<N, N>(&mut rng, 0.05);
    let q: SMatrix<f64, N, N> = random_spd(&mut rng, 0.1, 1e-4);
    c.bench_function("ekf/predict_n12", |b| {
        b.iter(|| {
            let mut g = black_box(g0);
            let mean = black_box(&f) * g.mean;
            black_box(g.predict(mean, black_box(&f), black_box(&q))).ok();
            g
        })
    });
}

criterion_group!(benches, bench_ekf);
criterion_main!(benches);
