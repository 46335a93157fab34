//! Device emulators (part of the product: the demo robot runs on them and the tests use them).
//!
//! - [`feetech`]: a byte-exact Feetech bus with per-servo register images and simulated motion.
//! - [`maestro`]: a Pololu Mini Maestro 24 command port whose analog inputs come from [`world`].
//! - [`clock`]: the injectable simulated clock that paces wire time.
//! - [`pty`]: serving an emulator on a pseudo-terminal for the `sim-bus`/`sim-maestro` commands.
//!
//! The same emulator code runs in-process (through an in-memory link implementing
//! [`crate::devices::servo::bus::SerialLink`]) and behind a pty.

pub mod clock;
pub mod feetech;
pub mod maestro;
pub mod pty;
pub mod world;

/// A small deterministic PRNG (SplitMix64) for fault injection; seeded, so runs repeat.
#[derive(Debug, Clone)]
pub struct SimRng(u64);

impl SimRng {
    /// A generator with the given seed.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform sample in `[0, 1)`.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// True with probability `p` (clamped to `[0, 1]`).
    pub fn chance(&mut self, p: f64) -> bool {
        p > 0.0 && self.next_f64() < p
    }
}
