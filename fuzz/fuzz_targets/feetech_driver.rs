//! The Feetech driver's reply handling: a link answers every transaction with bytes from the
//! input (each answer: one length byte, then that many bytes), and the driver starts, steps
//! and stops over it. Replies that are garbage, truncated, for the wrong servo or too long
//! must degrade health, never panic.
#![no_main]

use std::time::Duration;

use asha_server::devices::servo::bus::{BusError, SerialLink};
use asha_server::devices::servo::driver::{DriverOptions, FeetechBus, ServoSpec};
use asha_server::devices::servo::{Series, ServoId, ServoTicks};
use libfuzzer_sys::fuzz_target;

struct ScriptedLink {
    script: Vec<u8>,
    at: usize,
}

impl SerialLink for ScriptedLink {
    fn transact(
        &mut self,
        _tx: &[u8],
        rx: &mut [u8],
        expected_len: usize,
        _timeout: Duration,
    ) -> Result<usize, BusError> {
        if expected_len == 0 {
            return Ok(0);
        }
        let Some(&len) = self.script.get(self.at) else {
            return Ok(0);
        };
        self.at += 1;
        let available = &self.script[self.at.min(self.script.len())..];
        let n = usize::from(len)
            .min(available.len())
            .min(expected_len)
            .min(rx.len());
        rx[..n].copy_from_slice(&available[..n]);
        self.at += n;
        Ok(n)
    }

    fn baud(&self) -> u32 {
        1_000_000
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&selector, script)) = data.split_first() else {
        return;
    };
    let series = match selector % 3 {
        0 => Series::Sts,
        1 => Series::Scs,
        _ => Series::Smcl,
    };
    let specs: Vec<ServoSpec> = (1..=3)
        .map(|id| ServoSpec {
            id: ServoId::new(id).unwrap(),
            series,
        })
        .collect();
    let options = DriverOptions {
        dead_after: 2,
        probe_interval: 2,
        ..DriverOptions::default()
    };
    let link = ScriptedLink {
        script: script.to_vec(),
        at: 0,
    };
    let Ok(mut bus) = FeetechBus::with_link(Box::new(link), &specs, options) else {
        return;
    };
    let _ = bus.start();
    let goals: Vec<(ServoId, ServoTicks)> = specs
        .iter()
        .map(|spec| (spec.id, ServoTicks::new(512).unwrap()))
        .collect();
    for _ in 0..4 {
        if bus.step(&goals).is_err() {
            break;
        }
    }
    let _ = bus.states();
    let _ = bus.stop();
});
