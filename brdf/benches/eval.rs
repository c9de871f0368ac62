//! Cook–Torrance evaluations per second (DESIGN.md §8): one pair at a time, and a batch of
//! 1M direction pairs (on one thread, and on every core). The batch is written to
//! $GONIO_BENCH_DIR (default: the temp dir) as raw little-endian f64 (`wi.f64`, `wo.f64`:
//! N×3; `f.f64`: N×3 values) so that `benches/numpy_ct.py` times numpy on the same pairs and
//! checks it computes the same f. The one-thread batch's CPU time is printed too (mean of 30:
//! on a loaded machine the wall clock counts other processes' time; numpy_ct.py prints its
//! CPU time likewise). Group `patch_order`: the cost of one measured value of the patch
//! forward model at each order, and of choosing the order on a flat and on a sharp pose
//! (`-- patch_order`). `batch_1M_memory_floor` streams the same pairs through with almost no
//! arithmetic: the floor under any kernel on this machine.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use glam::DVec3;
use gonio_brdf::coords::spherical_to_vec;
use gonio_brdf::{Brdf, Material};
use std::hint::black_box;
use std::path::PathBuf;

const N: usize = 1_000_000;

/// splitmix64 → uniform in [0, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// 1M pairs: θ uniform in [0°, 85°], φ uniform — both directions above the horizon.
fn batch() -> (Vec<DVec3>, Vec<DVec3>) {
    let mut rng = Rng(2024);
    let mut dir =
        || spherical_to_vec(rng.next() * 85f64.to_radians(), rng.next() * std::f64::consts::TAU);
    (0..N).map(|_| (dir(), dir())).unzip()
}

fn write_f64s(path: PathBuf, values: impl Iterator<Item = f64>) {
    let bytes: Vec<u8> = values.flat_map(f64::to_le_bytes).collect();
    std::fs::write(&path, bytes).unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
}

fn export_batch(wi: &[DVec3], wo: &[DVec3], f: &[[f64; 3]]) {
    let dir = std::env::var_os("GONIO_BENCH_DIR").map_or_else(std::env::temp_dir, PathBuf::from);
    std::fs::create_dir_all(&dir).unwrap();
    let xyz = |v: &[DVec3]| v.iter().flat_map(|d| [d.x, d.y, d.z]).collect::<Vec<_>>();
    write_f64s(dir.join("wi.f64"), xyz(wi).into_iter());
    write_f64s(dir.join("wo.f64"), xyz(wo).into_iter());
    write_f64s(dir.join("f.f64"), f.iter().flatten().copied());
    eprintln!("batch written to {} (run benches/numpy_ct.py {})", dir.display(), dir.display());
}

fn bench(c: &mut Criterion) {
    let m = Material::preset("red-plastic").unwrap();
    let (wi, wo) = batch();
    let mut out = vec![[0.0; 3]; N];
    m.eval_batch(&wi, &wo, &mut out);
    export_batch(&wi, &wo, &out);

    let mut g = c.benchmark_group("cook_torrance");
    g.throughput(Throughput::Elements(1));
    let (a, b) = (spherical_to_vec(0.5, 0.0), spherical_to_vec(0.6, 3.0));
    g.bench_function("scalar", |bch| bch.iter(|| m.eval(black_box(a), black_box(b))));
    let mut k = 0usize;
    g.bench_function("scalar_varied", |bch| {
        bch.iter(|| {
            k = (k + 1) % N;
            m.eval(black_box(wi[k]), black_box(wo[k]))
        })
    });
    cpu_time_of_batch(&m, &wi, &wo, &mut out);
    g.throughput(Throughput::Elements(N as u64));
    // The memory floor: the same reads and writes with almost no arithmetic (what no kernel on
    // these 120 MB can beat), to show how far the batch is from it.
    g.bench_function("batch_1M_memory_floor", |bch| {
        bch.iter(|| {
            for ((o, a), b) in out.iter_mut().zip(black_box(&wi)).zip(black_box(&wo)) {
                *o = [a.x + b.x, a.y + b.y, a.z * b.z];
            }
        })
    });
    g.throughput(Throughput::Elements(N as u64));
    g.sample_size(20);
    // The output buffer is reused (written, never allocated, inside the timed loop).
    g.bench_function("batch_1M", |bch| {
        bch.iter(|| m.eval_batch(black_box(&wi), black_box(&wo), black_box(&mut out)))
    });
    // The same batch split over every core (`available_parallelism()` threads: 2 here).
    let Material::CookTorrance(ct) = &m else { panic!("red-plastic is a Cook–Torrance") };
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    eprintln!("batch_1M_parallel runs on {threads} threads");
    g.bench_function("batch_1M_parallel", |bch| {
        bch.iter(|| ct.eval_batch_parallel(black_box(&wi), black_box(&wo), black_box(&mut out)))
    });
    // The same batch through the generic per-pair loop (`eval` in a loop), for comparison.
    g.bench_function("batch_1M_scalar_loop", |bch| {
        bch.iter(|| {
            for ((o, &a), &b) in out.iter_mut().zip(&wi).zip(&wo) {
                *o = m.eval(black_box(a), black_box(b));
            }
        })
    });
    g.finish();
}

/// This thread's time on a CPU so far (Linux `/proc/thread-self/schedstat`, ns): unlike the
/// wall clock it does not count the time other processes had the core, so a loaded machine
/// still gives the kernel's own cost (compare with numpy_ct.py's CPU time).
fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// The one-thread batch's CPU time per call: the mean of 30 calls (the kernel's counter is
/// brought up to date at context switches and ticks, so one call's reading is not exact; 30
/// calls' total is, to a tick).
fn cpu_time_of_batch(m: &Material, wi: &[DVec3], wo: &[DVec3], out: &mut [[f64; 3]]) {
    const CALLS: u32 = 30;
    let Some(t0) = thread_cpu_ns() else {
        eprintln!("batch_1M CPU time: /proc/thread-self/schedstat unavailable");
        return;
    };
    for _ in 0..CALLS {
        m.eval_batch(black_box(wi), black_box(wo), black_box(&mut *out));
    }
    if let Some(t1) = thread_cpu_ns() {
        let per = t1.saturating_sub(t0) as f64 / f64::from(CALLS);
        eprintln!("batch_1M CPU time, mean of {CALLS}: {:.1} ms", per * 1e-6);
    }
}

fn patch_orders(c: &mut Criterion) {
    use gonio_brdf::patch::{Order, PatchGeometry, PatchWeight};
    let m = Material::preset("red-plastic").unwrap();
    let white = spherical_to_vec(30f64.to_radians(), 0.0);
    let geometry =
        PatchGeometry::new(20.0, 500.0, 400.0, PatchWeight::Centre).unwrap().with_white(white);
    let (wi, wo) = (spherical_to_vec(0.5, 0.0), spherical_to_vec(0.5, std::f64::consts::PI));
    let mut g = c.benchmark_group("patch_order");
    for order in [Order::Point, Order::Gauss(3), Order::Gauss(5), Order::Gauss(8), Order::Gauss(12)]
    {
        g.bench_function(order.name(), |b| {
            b.iter(|| geometry.measured(&m, black_box(wi), black_box(wo), order))
        });
    }
    let mean = PatchGeometry::new(20.0, 500.0, 400.0, PatchWeight::Mean).unwrap();
    g.bench_function("curvature_mean_estimate", |b| {
        b.iter(|| mean.measured(&m, black_box(wi), black_box(wo), Order::Curvature))
    });
    let flat = (spherical_to_vec(0.5, 0.0), spherical_to_vec(0.3, 1.0));
    let f = m.eval(flat.0, flat.1);
    let tol = f.map(|v| 1e-3 * v);
    eprintln!("flat pose: {:?}", geometry.choose(&m, flat.0, flat.1, tol).order);
    g.bench_function("choose_flat_pose", |b| {
        b.iter(|| geometry.choose(&m, black_box(flat.0), black_box(flat.1), tol))
    });
    let tol = m.eval(wi, wo).map(|v| 1e-3 * v);
    eprintln!("specular pose: {:?}", geometry.choose(&m, wi, wo, tol).order);
    g.bench_function("choose_specular_pose", |b| {
        b.iter(|| geometry.choose(&m, black_box(wi), black_box(wo), tol))
    });
    g.finish();
}

criterion_group!(benches, bench, patch_orders);
criterion_main!(benches);
