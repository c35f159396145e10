//! The cost of a policy served by another program (`cargo bench --bench policy_command`):
//! one round trip of a batch of Mountain Car states through a Python program that answers
//! a constant action (the framing alone: JSON out, JSON back, the pipe both ways), through
//! `scripts/policy_server.py` (the framing plus the e1 network in plain Python), and the
//! same network in process, at batch sizes 1 and 64 (a rollout step of one query, and of
//! a chunk of them).

use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use faer::Mat;
use ssw::policy::fixtures::PolicyFixture;
use ssw::policy::process::ProcessPolicy;
use ssw::policy::{Policy, PolicyScratch};
use ssw::seed::Rng;

const CONSTANT: &str = "import json, sys\n\
for line in sys.stdin:\n    \
k = len(json.loads(line)['states'])\n    \
print(json.dumps({'actions': [2] * k}), flush=True)\n";

fn bench(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let fixture = root.join("fixtures/policies/mountaincar/e1.json");
    let constant = std::env::temp_dir().join("ssw-bench-constant-policy.py");
    std::fs::write(&constant, CONSTANT).expect("temporary directory is writable");
    let server = format!(
        "python3 {} {}",
        root.join("scripts/policy_server.py").display(),
        fixture.display()
    );
    let programs = [
        ("constant", format!("python3 {}", constant.display())),
        ("server", server),
    ];
    let e1 = PolicyFixture::load(&fixture).expect("the e1 fixture loads");
    for rows in [1usize, 64] {
        let states = Mat::from_fn(rows, 3, |i, j| match j {
            0 => -0.6 + 0.01 * i as f64,
            1 => 0.001 * i as f64,
            _ => i as f64,
        });
        let mut rngs: Vec<Rng> = (0..rows)
            .map(|i| ssw::seed::stream(0, &format!("b{i}")))
            .collect();
        let mut out = vec![0; rows];
        let mut scratch = PolicyScratch::default();
        for (name, command) in &programs {
            let p =
                ProcessPolicy::start(command, 3, Duration::from_secs(30)).expect("python3 starts");
            c.bench_function(&format!("policy_command_{name}_{rows}_states"), |b| {
                b.iter(|| {
                    p.act(states.as_ref(), &mut rngs, &mut scratch, &mut out)
                        .expect("the program answers")
                })
            });
        }
        c.bench_function(&format!("policy_in_process_{rows}_states"), |b| {
            b.iter(|| {
                e1.policy
                    .act(states.as_ref(), &mut rngs, &mut scratch, &mut out)
                    .expect("in-process networks never fail")
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
