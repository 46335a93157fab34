//! The Maestro both ways: the emulator's command parser (host → board bytes, with and without
//! CRC) and the driver's reply handling (board → host bytes from the input).
#![no_main]

use std::time::Duration;

use asha_server::devices::maestro::Channel;
use asha_server::devices::maestro::driver::MaestroBoard;
use asha_server::devices::maestro::packet::CommandParser;
use asha_server::devices::servo::bus::{BusError, SerialLink};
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
        let available = &self.script[self.at.min(self.script.len())..];
        let n = available.len().min(expected_len).min(rx.len());
        rx[..n].copy_from_slice(&available[..n]);
        self.at += n;
        Ok(n)
    }

    fn baud(&self) -> u32 {
        115_200
    }
}

fuzz_target!(|data: &[u8]| {
    let mut out = Vec::new();
    for crc in [false, true] {
        let mut parser = CommandParser::new(12, crc);
        for &byte in data {
            parser.push(byte, &mut out);
            if out.len() > 64 {
                out.clear();
            }
        }
    }
    let outputs: Vec<Channel> = (12..16).map(|raw| Channel::new(raw).unwrap()).collect();
    let mut board = MaestroBoard::with_link(
        Box::new(ScriptedLink {
            script: data.to_vec(),
            at: 0,
        }),
        &outputs,
    );
    let _ = board.start();
    let channels: Vec<Channel> = (0..12).map(|raw| Channel::new(raw).unwrap()).collect();
    let mut values = [0u16; 12];
    for _ in 0..3 {
        // Any reply bytes: an error or 12 values, never a panic (the values are the bus's; the
        // pressure and potentiometer consumers bound them).
        let _ = board.read_analog(&channels, &mut values);
    }
    let _ = board.moving();
    let _ = board.stop();
});
