//! SSW combination throughput (`cargo bench --bench combine`): 2 methods x 5 members
//! over 100,000 queries with a 1,000-row reference set, and the same at 10,000 queries
//! to show the cost is linear in the number of queries.

use criterion::{Criterion, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use ssw::Scalar;
use ssw::combine::{MethodPredictions, SswConfig, combine};
use ssw::seed::Rng;
use std::hint::black_box;

fn rows(n: usize, rng: &mut Rng) -> Vec<Vec<Scalar>> {
    (0..n)
        .map(|_| {
            let centre: Scalar = rng.random_range(-100.0..0.0);
            let spread: Scalar = rng.random_range(0.01..5.0);
            (0..5)
                .map(|_| centre + spread * rng.random_range(-1.0..1.0))
                .collect()
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let mut rng = Rng::seed_from_u64(1);
    for queries in [10_000usize, 100_000] {
        let methods: Vec<MethodPredictions> = ["fqe", "mb"]
            .iter()
            .map(|name| {
                MethodPredictions::from_rows(name, &rows(1000, &mut rng), &rows(queries, &mut rng))
                    .unwrap()
            })
            .collect();
        let cfg = SswConfig::default().check().unwrap();
        c.bench_function(&format!("ssw_combine_2x5_{queries}q_1000ref"), |b| {
            b.iter(|| black_box(combine(&methods, &cfg).unwrap().estimate[0]))
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
