//! The control step allocates nothing in steady state (ARCHITECTURE.md's control-thread
//! invariant), proved by counting every allocation the stepping thread makes.
//!
//! A counting global allocator counts only while this thread has counting switched on; the
//! test drives the real `Controller` on the emulated Open Arms robot (bus workers, emulators,
//! IK with its look-ahead, the law, telemetry frames) with a fresh tracker, glove, headset,
//! pedal and face sample before every step, as the Zenoh callbacks would, and counts only the
//! steps themselves.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::Arc;
use std::sync::mpsc::sync_channel;
use std::time::Duration;

use asha_operator::script::{Script, ScriptKind};
use asha_server::app::open_robot_devices;
use asha_server::app::shutdown::Shutdown;
use asha_server::clock::{Clock, SystemClock};
use asha_server::config::robot::RobotConfig;
use asha_server::control::law::{LawConfig, Mode};
use asha_server::control::runner::{ControlCounters, ControlParts, Controller};
use asha_server::transport::inputs::InputHub;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static FIRST: std::cell::RefCell<Option<String>> = const { std::cell::RefCell::new(None) };
}

fn note_allocation() {
    let _ = COUNTING.try_with(|counting| {
        if counting.get() {
            let _ = ALLOCATIONS.try_with(|count| count.set(count.get() + 1));
            // Where the first one came from, for the failure message (counting is off while the
            // backtrace itself allocates).
            counting.set(false);
            let _ = FIRST.try_with(|first| {
                if first.borrow().is_none() {
                    let trace = std::backtrace::Backtrace::force_capture().to_string();
                    *first.borrow_mut() = Some(trace);
                }
            });
            counting.set(true);
        }
    });
}

struct CountingAllocator;

// SAFETY: every call is forwarded unchanged to the system allocator; the only addition is a
// thread-local counter that never allocates (const-initialised `Cell`s).
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        // SAFETY: same contract as our caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        // SAFETY: same contract as our caller's.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_allocation();
        // SAFETY: same contract as our caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as our caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

fn counted<T>(work: impl FnOnce() -> T) -> (T, u64) {
    ALLOCATIONS.with(|count| count.set(0));
    COUNTING.with(|counting| counting.set(true));
    let result = work();
    COUNTING.with(|counting| counting.set(false));
    (result, ALLOCATIONS.with(Cell::get))
}

const PILOT: &str = "pilot-station";

#[test]
fn steady_state_control_steps_do_not_allocate() {
    let config = Arc::new(RobotConfig::builtin_demo().unwrap());
    let law = LawConfig::new(config.law.clone()).unwrap();
    let clock: Arc<dyn Clock> = Arc::new(SystemClock::new());
    let robot = open_robot_devices(&config, &law, clock.clone()).unwrap();
    let hub = Arc::new(InputHub::new());
    hub.operator_liveliness(PILOT, true);
    hub.take_control(PILOT).unwrap();
    let (telemetry_tx, telemetry_rx) = sync_channel(16);
    let (recycle_tx, recycle_rx) = sync_channel(16);
    let shutdown = Shutdown::new();
    let mut controller = Controller::new(ControlParts {
        settings: Arc::new(config.controller_settings()),
        hub: hub.clone(),
        clock: clock.clone(),
        robot,
        base: None,
        telemetry: telemetry_tx,
        recycled: recycle_rx,
        shutdown: shutdown.clone(),
        counters: Arc::new(ControlCounters::default()),
    })
    .unwrap();

    let script = Script::new(ScriptKind::Demo);
    let mut seq = 0u64;
    let mut feed = |t_s: f64| {
        seq += 1;
        let frames = script.frames_at(t_s, seq, clock.wall_us());
        let rx_us = clock.monotonic_us();
        let sender = Some(PILOT);
        hub.ingest(
            &hub.trackers,
            &asha_protocol::encode(&frames.trackers).unwrap(),
            sender,
            rx_us,
        )
        .unwrap();
        hub.ingest(
            &hub.hmd,
            &asha_protocol::encode(&frames.hmd).unwrap(),
            sender,
            rx_us,
        )
        .unwrap();
        hub.ingest(
            &hub.gloves,
            &asha_protocol::encode(&frames.gloves).unwrap(),
            sender,
            rx_us,
        )
        .unwrap();
        hub.ingest(
            &hub.pedals,
            &asha_protocol::encode(&frames.pedals).unwrap(),
            sender,
            rx_us,
        )
        .unwrap();
        hub.ingest(
            &hub.face,
            &asha_protocol::encode(&frames.face).unwrap(),
            sender,
            rx_us,
        )
        .unwrap();
    };
    // The telemetry thread's part: take each frame and hand it back for reuse.
    let recycle = |modes: &mut Vec<Mode>, active_arms: &mut u64| {
        while let Ok(frame) = telemetry_rx.try_recv() {
            modes.push(frame.outputs.mode);
            *active_arms += frame.arms.iter().filter(|arm| arm.active).count() as u64;
            let _ = recycle_tx.try_send(frame);
        }
    };

    let (mut modes, mut active_arms) = (Vec::with_capacity(4096), 0);
    // Warm-up past the soft start (2 s): buffers reach their steady sizes.
    let period = Duration::from_millis(5);
    let steps_per_s = 200.0;
    let mut t_s = 0.0;
    for _ in 0..600 {
        feed(t_s);
        controller.step(clock.monotonic_us());
        recycle(&mut modes, &mut active_arms);
        t_s += 1.0 / steps_per_s;
        std::thread::sleep(period);
    }
    assert_eq!(modes.last(), Some(&Mode::Teleop), "warm-up ends in teleop");

    let (n_steps, mut total) = (1_000, 0);
    modes.clear();
    active_arms = 0;
    for _ in 0..n_steps {
        feed(t_s);
        let now_us = clock.monotonic_us();
        let ((), allocations) = counted(|| controller.step(now_us));
        total += allocations;
        recycle(&mut modes, &mut active_arms);
        t_s += 1.0 / steps_per_s;
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(modes.iter().all(|mode| *mode == Mode::Teleop), "{modes:?}");
    assert!(active_arms > n_steps, "both arms solved IK: {active_arms}");
    let first = FIRST
        .with(|first| first.borrow().clone())
        .unwrap_or_default();
    assert_eq!(
        total, 0,
        "allocations in {n_steps} control steps; the first one:\n{first}"
    );
    shutdown.cancel();
}
