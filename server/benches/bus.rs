//! Bus-cycle benchmark: one SYNC_WRITE of 14 goals plus one SYNC_READ of 14 state blocks,
//! against the Feetech emulator in-process (wire time paced on the real clock) and behind a
//! pseudo-terminal (the real serial driver), next to the wire-time model at 1 Mbps.
//!
//! Run with `cargo bench -p asha-server --bench bus`.

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use asha_server::devices::servo::bus::wire_time;
use asha_server::devices::servo::driver::{DriverOptions, FeetechBus, ServoSpec};
use asha_server::devices::servo::packet::STATUS_OVERHEAD;
use asha_server::devices::servo::reg::STATE_BLOCK_LEN;
use asha_server::devices::servo::{Series, ServoId, ServoTicks};
use asha_server::sim::clock::RealClock;
use asha_server::sim::feetech::{EmulatedLink, FeetechBusEmulator};
use asha_server::sim::pty::{PtyLink, serve_feetech};
use criterion::{Criterion, criterion_group, criterion_main};

const N_SERVOS: u8 = 14;
const BAUD: u32 = 1_000_000;

fn specs() -> Vec<ServoSpec> {
    (1..=N_SERVOS)
        .map(|raw| ServoSpec {
            id: ServoId::new(raw).expect("valid id"),
            series: Series::Sts,
        })
        .collect()
}

fn goals() -> Vec<(ServoId, ServoTicks)> {
    specs()
        .iter()
        .map(|spec| (spec.id, ServoTicks::new(2048).expect("valid ticks")))
        .collect()
}

fn emulator() -> Arc<Mutex<FeetechBusEmulator>> {
    Arc::new(Mutex::new(FeetechBusEmulator::with_servos(
        BAUD,
        Series::Sts,
        specs().iter().map(|spec| spec.id),
    )))
}

fn model_cycle() -> Duration {
    let n = usize::from(N_SERVOS);
    let write = 8 + n * 3;
    let request = 8 + n;
    let replies = n * (STATUS_OVERHEAD + usize::from(STATE_BLOCK_LEN));
    wire_time(write + request + replies, BAUD)
}

fn bus_cycle(c: &mut Criterion) {
    let model = model_cycle();
    eprintln!(
        "wire-time model, 14 servos, state block {STATE_BLOCK_LEN} B, 1 Mbps, RDT 0: {:.2} ms = {:.0} cycles/s (+ ~1.5 ms of USB round trip, docs/hardware.md \"Bus timing budget\": ~{:.0} Hz)",
        model.as_secs_f64() * 1e3,
        1.0 / model.as_secs_f64(),
        1.0 / (model.as_secs_f64() + 1.5e-3)
    );
    let goals = goals();

    let link = EmulatedLink::new(emulator(), Arc::new(RealClock::new()));
    let mut bus =
        FeetechBus::with_link(Box::new(link), &specs(), DriverOptions::default()).expect("driver");
    bus.start().expect("start");
    c.bench_function("cycle_14_servos_in_process", |b| {
        b.iter(|| bus.step(&goals).expect("step"))
    });

    let dir = std::env::temp_dir().join(format!("asha-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let link_path = dir.join("ttyBENCH");
    let mut pty = PtyLink::create(&link_path).expect("pty");
    let stop = Arc::new(AtomicBool::new(false));
    let emulator = emulator();
    let server = {
        let stop = stop.clone();
        let emulator = emulator.clone();
        std::thread::spawn(move || serve_feetech(&mut pty, &emulator, &RealClock::new(), &stop))
    };
    // A loaded 2-core machine can delay the emulator thread by milliseconds; a wider margin keeps
    // such hiccups from turning into retries that would distort the cycle time.
    let options = DriverOptions {
        timeout_margin: Duration::from_millis(10),
        ..DriverOptions::default()
    };
    let mut bus = FeetechBus::open(
        link_path.to_str().expect("utf-8 path"),
        BAUD,
        &specs(),
        options,
    )
    .expect("open pty");
    bus.start().expect("start");
    c.bench_function("cycle_14_servos_pty", |b| {
        b.iter(|| bus.step(&goals).expect("step"))
    });
    let stats = *bus.stats();
    eprintln!("pty driver stats after bench: {stats:?}");
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = server.join();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(Duration::from_secs(4));
    targets = bus_cycle
}
criterion_main!(benches);
