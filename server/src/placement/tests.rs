//! Tests of thread placement on the machine the tests run on (each in its own thread, so the
//! test harness's threads keep their scheduling).

use super::*;

fn on_new_thread<T: Send + 'static>(body: impl FnOnce() -> T + Send + 'static) -> T {
    std::thread::spawn(body).join().expect("test thread")
}

#[test]
fn default_placement_asks_for_nothing_and_succeeds() {
    assert!(Placement::default().is_default());
    assert_eq!(
        on_new_thread(|| apply_to_current_thread(&Placement::default())),
        Ok(())
    );
}

#[cfg(target_os = "linux")]
#[test]
fn pinning_to_the_first_core_succeeds() {
    let placement = Placement {
        cpus: vec![0],
        realtime_priority: 0,
    };
    assert_eq!(
        on_new_thread(move || apply_to_current_thread(&placement)),
        Ok(())
    );
}

#[cfg(target_os = "linux")]
#[test]
fn pinning_to_a_missing_core_is_an_error_naming_it() {
    for cpu in [1000, 100_000] {
        let placement = Placement {
            cpus: vec![cpu],
            realtime_priority: 0,
        };
        let error = on_new_thread(move || apply_to_current_thread(&placement)).unwrap_err();
        assert!(matches!(error, PlacementError::Affinity { .. }), "{error}");
        assert!(error.to_string().contains(&cpu.to_string()), "{error}");
    }
}

#[cfg(target_os = "linux")]
#[test]
fn realtime_priority_is_applied_or_refused_cleanly() {
    let placement = Placement {
        cpus: Vec::new(),
        realtime_priority: 5,
    };
    let (result, fifo) = on_new_thread(move || {
        let result = apply_to_current_thread(&placement);
        (result, current_thread_is_fifo())
    });
    match result {
        Ok(()) => assert!(fifo, "applied, so the thread runs SCHED_FIFO"),
        Err(error) => {
            assert!(
                matches!(error, PlacementError::Realtime { priority: 5, .. }),
                "{error}"
            );
            assert!(!fifo);
        }
    }
}

#[cfg(target_os = "linux")]
#[test]
fn the_timer_slack_is_tightened_for_the_calling_thread_and_those_it_creates() {
    let (applied, own, other) = on_new_thread(|| {
        let applied = tighten_timer_slack();
        let own = os::timer_slack_ns();
        (applied, own, on_new_thread(os::timer_slack_ns))
    });
    assert!(applied);
    assert_eq!(own, 1, "the calling thread sleeps with 1 ns of slack");
    assert_eq!(other, 1, "threads it creates inherit the slack");
}
