//! Tests of the shutdown fan-out: the flag and the token move together.

use super::*;

#[tokio::test]
async fn cancel_sets_the_flag_and_wakes_waiters_and_children() {
    let shutdown = Shutdown::new();
    let child = shutdown.child_token();
    let waiter = {
        let shutdown = shutdown.clone();
        tokio::spawn(async move { shutdown.requested().await })
    };
    assert!(!shutdown.is_requested());
    assert!(!child.is_cancelled());
    shutdown.clone().cancel();
    assert!(shutdown.is_requested());
    assert!(shutdown.flag().load(Ordering::SeqCst));
    assert!(child.is_cancelled());
    tokio::time::timeout(std::time::Duration::from_secs(5), waiter)
        .await
        .expect("the waiter wakes")
        .unwrap();
}

#[test]
fn a_child_cancelled_alone_does_not_stop_the_process() {
    let shutdown = Shutdown::new();
    let child = shutdown.child_token();
    child.cancel();
    assert!(!shutdown.is_requested());
}
