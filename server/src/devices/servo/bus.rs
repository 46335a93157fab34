//! The narrow byte-level I/O trait the Feetech and Maestro drivers talk through, and its
//! `serialport` implementation.
//!
//! One method, [`SerialLink::transact`]: discard stale input, write a request, then collect up to
//! `expected_len` reply bytes or give up at the timeout. Emulators implement the same trait
//! in-process (`sim::feetech::EmulatedLink`), and the real driver also runs unchanged against an
//! emulator behind a pseudo-terminal.

use std::io::{Read, Write};
use std::time::{Duration, Instant};

/// I/O failures of a link (timeouts are not errors: `transact` returns the bytes it got).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BusError {
    /// The port could not be opened.
    #[error("cannot open serial port {path} at {baud} baud")]
    Open {
        /// Device path.
        path: String,
        /// Requested baud rate.
        baud: u32,
        /// Cause.
        #[source]
        source: serialport::Error,
    },
    /// Reading or writing the port failed.
    #[error("serial i/o failed on {path}")]
    Io {
        /// Device path.
        path: String,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// The request does not fit the link's buffers or the reply buffer is too small.
    #[error(
        "request of {tx_len} bytes expecting {expected_len} does not fit a {rx_capacity}-byte reply buffer"
    )]
    BufferTooSmall {
        /// Request length.
        tx_len: usize,
        /// Reply bytes expected.
        expected_len: usize,
        /// Reply buffer capacity.
        rx_capacity: usize,
    },
    /// The emulated device behind an in-process link is gone.
    #[error("link closed")]
    Closed,
}

/// A half-duplex byte link to a device bus.
pub trait SerialLink: Send {
    /// Discards stale input, writes `tx`, then reads into `rx` until `expected_len` bytes
    /// arrived or `timeout` elapsed after the write. Returns the number of bytes read, which is
    /// less than `expected_len` on timeout. `expected_len == 0` writes only.
    fn transact(
        &mut self,
        tx: &[u8],
        rx: &mut [u8],
        expected_len: usize,
        timeout: Duration,
    ) -> Result<usize, BusError>;

    /// The baud rate the bus runs at (used for timeout budgets).
    fn baud(&self) -> u32;
}

/// Time one byte takes on an 8N1 line at `baud` (10 bit times).
pub fn byte_time(baud: u32) -> Duration {
    Duration::from_nanos(10_000_000_000 / u64::from(baud.max(1)))
}

/// Wire time of `n_bytes` at `baud`.
pub fn wire_time(n_bytes: usize, baud: u32) -> Duration {
    Duration::from_nanos(10_000_000_000 * n_bytes as u64 / u64::from(baud.max(1)))
}

/// A real serial port (FE-URT-1, Maestro command port, or a pseudo-terminal).
pub struct SerialPortLink {
    port: serialport::TTYPort,
    path: String,
    baud: u32,
}

impl std::fmt::Debug for SerialPortLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SerialPortLink")
            .field("path", &self.path)
            .field("baud", &self.baud)
            .finish()
    }
}

impl SerialPortLink {
    /// Opens `path` at `baud`, 8N1, no flow control.
    pub fn open(path: &str, baud: u32) -> Result<Self, BusError> {
        let port = serialport::new(path, baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .timeout(Duration::from_millis(10))
            .open_native()
            .map_err(|source| BusError::Open {
                path: path.to_owned(),
                baud,
                source,
            })?;
        Ok(Self {
            port,
            path: path.to_owned(),
            baud,
        })
    }

    fn io_error(&self, source: std::io::Error) -> BusError {
        BusError::Io {
            path: self.path.clone(),
            source,
        }
    }
}

/// Refuses a transaction whose expected reply does not fit the receive buffer (every link
/// implementation checks this first).
pub fn check_capacity(tx: &[u8], rx: &[u8], expected_len: usize) -> Result<(), BusError> {
    if expected_len > rx.len() {
        return Err(BusError::BufferTooSmall {
            tx_len: tx.len(),
            expected_len,
            rx_capacity: rx.len(),
        });
    }
    Ok(())
}

impl SerialLink for SerialPortLink {
    fn transact(
        &mut self,
        tx: &[u8],
        rx: &mut [u8],
        expected_len: usize,
        timeout: Duration,
    ) -> Result<usize, BusError> {
        check_capacity(tx, rx, expected_len)?;
        use serialport::SerialPort;
        // Stale bytes would desynchronise the parser (the C++ SDK's rFlushSCS does the same).
        self.port
            .clear(serialport::ClearBuffer::Input)
            .map_err(|error| self.io_error(error.into()))?;
        self.port
            .write_all(tx)
            .map_err(|error| self.io_error(error))?;
        self.port.flush().map_err(|error| self.io_error(error))?;
        let deadline = Instant::now() + timeout;
        let mut n_read = 0;
        while n_read < expected_len {
            let now = Instant::now();
            if now >= deadline {
                break;
            }
            self.port
                .set_timeout(deadline - now)
                .map_err(|error| self.io_error(error.into()))?;
            match self.port.read(&mut rx[n_read..expected_len]) {
                Ok(0) => break,
                Ok(n) => n_read += n,
                Err(error) if error.kind() == std::io::ErrorKind::TimedOut => break,
                Err(error) if error.kind() == std::io::ErrorKind::Interrupted => {}
                Err(error) => return Err(self.io_error(error)),
            }
        }
        Ok(n_read)
    }

    fn baud(&self) -> u32 {
        self.baud
    }
}
