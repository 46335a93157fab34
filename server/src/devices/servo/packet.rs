//! Pure Feetech FT-SCS packet codec: instruction and status packets, checksums, error bits,
//! and a streaming [`Receiver`] that resynchronises after garbage.
//!
//! ```text
//! instruction: FF FF | ID | LEN = N+2 | INSTR | P1..PN | CHK
//! status:      FF FF | ID | LEN = M+2 | ERROR | D1..DM | CHK
//! CHK = !(ID + LEN + INSTR/ERROR + params...) (mod 256)
//! ```
//!
//! Nothing here does I/O or reads a clock; encoders append to a caller-owned `Vec` so the
//! control loop can reuse one buffer without allocating.

use std::fmt;

/// The two header bytes every packet starts with.
pub const HEADER: [u8; 2] = [0xFF, 0xFF];
/// Broadcast ID: every servo acts, none replies (except to PING).
pub const BROADCAST_ID: u8 = 0xFE;
/// Largest LENGTH byte the SDK accepts (`RXPACKET_MAX_LEN`).
pub const MAX_LENGTH: u8 = 250;
/// Largest number of parameter bytes in one packet (LENGTH minus instruction and checksum).
pub const MAX_PARAMS: usize = MAX_LENGTH as usize - 2;
/// Bytes a status packet adds around its data (header, ID, LENGTH, ERROR, CHECKSUM).
pub const STATUS_OVERHEAD: usize = 6;

/// Instruction codes (docs/hardware.md, Frames). Implemented by number: 0x06 and 0x0A are both called
/// "reset" in different Feetech documents.
pub mod instr {
    /// Ping; the reply carries no data.
    pub const PING: u8 = 0x01;
    /// Read `len` bytes from `addr`.
    pub const READ: u8 = 0x02;
    /// Write bytes from `addr`.
    pub const WRITE: u8 = 0x03;
    /// Buffered write, applied on [`ACTION`].
    pub const REG_WRITE: u8 = 0x04;
    /// Apply buffered REG_WRITEs.
    pub const ACTION: u8 = 0x05;
    /// Restore the factory EEPROM image (ID becomes 1).
    pub const RESET: u8 = 0x06;
    /// Reset state / clear the multi-turn count ("ANGLE RESET").
    pub const RESET_STATE: u8 = 0x0A;
    /// Offset calibration (HLS series).
    pub const OFFSET_CALIBRATION: u8 = 0x0B;
    /// Read the same block from several servos; each answers with its own status packet.
    pub const SYNC_READ: u8 = 0x82;
    /// Write the same block to several servos; no reply.
    pub const SYNC_WRITE: u8 = 0x83;
}

/// The status packet's ERROR byte (same bits as the Servo Status register, address 65).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ErrorFlags(u8);

impl ErrorFlags {
    /// Input voltage out of range.
    pub const VOLTAGE: Self = Self(0x01);
    /// Angle / magnetic-encoder sensor error.
    pub const ANGLE_SENSOR: Self = Self(0x02);
    /// Over temperature.
    pub const OVERHEAT: Self = Self(0x04);
    /// Over current.
    pub const OVERCURRENT: Self = Self(0x08);
    /// Overload.
    pub const OVERLOAD: Self = Self(0x20);
    /// No error.
    pub const NONE: Self = Self(0);

    /// Wraps a raw ERROR byte.
    pub fn from_bits(bits: u8) -> Self {
        Self(bits)
    }

    /// The raw byte.
    pub fn bits(self) -> u8 {
        self.0
    }

    /// Whether every bit of `other` is set.
    pub fn contains(self, other: Self) -> bool {
        self.0 & other.0 == other.0 && other.0 != 0
    }

    /// Whether no bit is set.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Union of two flag sets.
    pub fn union(self, other: Self) -> Self {
        Self(self.0 | other.0)
    }
}

impl fmt::Display for ErrorFlags {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_empty() {
            return f.write_str("none");
        }
        let names = [
            (Self::VOLTAGE, "voltage"),
            (Self::ANGLE_SENSOR, "angle-sensor"),
            (Self::OVERHEAT, "overheat"),
            (Self::OVERCURRENT, "overcurrent"),
            (Self::OVERLOAD, "overload"),
        ];
        let mut first = true;
        for (flag, name) in names {
            if self.contains(flag) {
                if !first {
                    f.write_str("+")?;
                }
                f.write_str(name)?;
                first = false;
            }
        }
        let unknown = self.0 & !0x2F;
        if unknown != 0 {
            if !first {
                f.write_str("+")?;
            }
            write!(f, "0x{unknown:02X}")?;
        }
        Ok(())
    }
}

/// Feetech checksum over ID, LENGTH, INSTRUCTION/ERROR and parameters.
pub fn checksum(body: &[u8]) -> u8 {
    !body.iter().fold(0u8, |sum, &byte| sum.wrapping_add(byte))
}

/// Errors building or interpreting packets.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum PacketError {
    /// The parameters do not fit one packet.
    #[error("{n_params} parameter bytes exceed the {MAX_PARAMS}-byte packet limit")]
    TooLong {
        /// Parameter bytes requested.
        n_params: usize,
    },
    /// An instruction's parameter count does not match its layout.
    #[error("instruction 0x{instr:02X} has a malformed parameter block of {n_params} bytes")]
    MalformedParams {
        /// Instruction code.
        instr: u8,
        /// Parameter bytes received.
        n_params: usize,
    },
    /// The instruction code is not part of the FT-SCS protocol.
    #[error("unknown instruction 0x{0:02X}")]
    UnknownInstruction(u8),
}

/// Appends one instruction packet to `out` (which is not cleared).
pub fn encode_instruction_into(
    out: &mut Vec<u8>,
    id: u8,
    instr: u8,
    params: &[u8],
) -> Result<(), PacketError> {
    encode_frame_into(out, id, instr, params)
}

/// Appends one status packet to `out` (which is not cleared).
pub fn encode_status_into(
    out: &mut Vec<u8>,
    id: u8,
    error: ErrorFlags,
    data: &[u8],
) -> Result<(), PacketError> {
    encode_frame_into(out, id, error.bits(), data)
}

fn encode_frame_into(
    out: &mut Vec<u8>,
    id: u8,
    code: u8,
    params: &[u8],
) -> Result<(), PacketError> {
    if params.len() > MAX_PARAMS {
        return Err(PacketError::TooLong {
            n_params: params.len(),
        });
    }
    let start = out.len();
    out.extend_from_slice(&HEADER);
    out.push(id);
    out.push((params.len() + 2) as u8);
    out.push(code);
    out.extend_from_slice(params);
    let sum = checksum(&out[start + 2..]);
    out.push(sum);
    Ok(())
}

/// Incremental SYNC_WRITE encoder: header first, then one `push` per servo, then `finish`.
/// Writes into a caller-owned buffer so the steady-state loop does not allocate.
#[derive(Debug)]
pub struct SyncWriteBuilder<'a> {
    out: &'a mut Vec<u8>,
    start: usize,
    data_len: u8,
    n_servos: usize,
}

impl<'a> SyncWriteBuilder<'a> {
    /// Starts a SYNC_WRITE of `data_len` bytes per servo at `addr`, appending to `out`.
    pub fn new(out: &'a mut Vec<u8>, addr: u8, data_len: u8) -> Self {
        let start = out.len();
        out.extend_from_slice(&[
            0xFF,
            0xFF,
            BROADCAST_ID,
            0,
            instr::SYNC_WRITE,
            addr,
            data_len,
        ]);
        Self {
            out,
            start,
            data_len,
            n_servos: 0,
        }
    }

    /// Adds one servo's data; `data` must be exactly `data_len` bytes.
    pub fn push(&mut self, id: u8, data: &[u8]) -> Result<(), PacketError> {
        if data.len() != usize::from(self.data_len) {
            return Err(PacketError::MalformedParams {
                instr: instr::SYNC_WRITE,
                n_params: data.len(),
            });
        }
        let n_params = 2 + (self.n_servos + 1) * (usize::from(self.data_len) + 1);
        if n_params > MAX_PARAMS {
            return Err(PacketError::TooLong { n_params });
        }
        self.out.push(id);
        self.out.extend_from_slice(data);
        self.n_servos += 1;
        Ok(())
    }

    /// Fixes LENGTH and appends the checksum; returns the number of servos in the packet.
    pub fn finish(self) -> usize {
        let n_params = 2 + self.n_servos * (usize::from(self.data_len) + 1);
        self.out[self.start + 3] = (n_params + 2) as u8;
        let sum = checksum(&self.out[self.start + 2..]);
        self.out.push(sum);
        self.n_servos
    }
}

/// A decoded instruction, borrowing its parameters from a [`Frame`] (or from the caller when
/// encoding).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Instruction<'a> {
    /// PING.
    Ping {
        /// Target (or broadcast).
        id: u8,
    },
    /// READ `len` bytes at `addr`.
    Read {
        /// Target.
        id: u8,
        /// Start address.
        addr: u8,
        /// Byte count.
        len: u8,
    },
    /// WRITE `data` at `addr`.
    Write {
        /// Target (or broadcast).
        id: u8,
        /// Start address.
        addr: u8,
        /// Bytes to write.
        data: &'a [u8],
    },
    /// REG_WRITE (buffered write).
    RegWrite {
        /// Target (or broadcast).
        id: u8,
        /// Start address.
        addr: u8,
        /// Bytes to write on ACTION.
        data: &'a [u8],
    },
    /// ACTION.
    Action {
        /// Target (usually broadcast).
        id: u8,
    },
    /// RESET (0x06): factory image.
    Reset {
        /// Target.
        id: u8,
    },
    /// RESET STATE (0x0A): clear the multi-turn count.
    ResetState {
        /// Target.
        id: u8,
    },
    /// OFFSET CALIBRATION (0x0B, HLS).
    OffsetCalibration {
        /// Target.
        id: u8,
        /// Raw two parameter bytes.
        position: [u8; 2],
    },
    /// SYNC_READ `len` bytes at `addr` from each of `ids`.
    SyncRead {
        /// Start address.
        addr: u8,
        /// Bytes per servo.
        len: u8,
        /// Servos, in reply order.
        ids: &'a [u8],
    },
    /// SYNC_WRITE: `entries` is the flattened `id, d0..d(len-1)` sequence.
    SyncWrite {
        /// Start address.
        addr: u8,
        /// Bytes per servo.
        len: u8,
        /// Flattened entries.
        entries: &'a [u8],
    },
}

impl<'a> Instruction<'a> {
    /// Interprets a received frame as an instruction.
    pub fn parse(frame: &'a Frame) -> Result<Self, PacketError> {
        let params = frame.params();
        let id = frame.id;
        let code = frame.code;
        let malformed = || PacketError::MalformedParams {
            instr: code,
            n_params: params.len(),
        };
        let no_params = |instruction: Self| {
            if params.is_empty() {
                Ok(instruction)
            } else {
                Err(malformed())
            }
        };
        Ok(match code {
            instr::PING => no_params(Self::Ping { id })?,
            instr::ACTION => no_params(Self::Action { id })?,
            instr::RESET => no_params(Self::Reset { id })?,
            instr::RESET_STATE => no_params(Self::ResetState { id })?,
            instr::READ => match params {
                [addr, len] => Self::Read {
                    id,
                    addr: *addr,
                    len: *len,
                },
                _ => return Err(malformed()),
            },
            instr::WRITE | instr::REG_WRITE => match params {
                [addr, data @ ..] if !data.is_empty() => {
                    if code == instr::WRITE {
                        Self::Write {
                            id,
                            addr: *addr,
                            data,
                        }
                    } else {
                        Self::RegWrite {
                            id,
                            addr: *addr,
                            data,
                        }
                    }
                }
                _ => return Err(malformed()),
            },
            instr::OFFSET_CALIBRATION => match params {
                [lo, hi] => Self::OffsetCalibration {
                    id,
                    position: [*lo, *hi],
                },
                _ => return Err(malformed()),
            },
            instr::SYNC_READ => match params {
                [addr, len, ids @ ..] if *len > 0 => Self::SyncRead {
                    addr: *addr,
                    len: *len,
                    ids,
                },
                _ => return Err(malformed()),
            },
            instr::SYNC_WRITE => match params {
                [addr, len, entries @ ..]
                    if *len > 0 && entries.len() % (usize::from(*len) + 1) == 0 =>
                {
                    Self::SyncWrite {
                        addr: *addr,
                        len: *len,
                        entries,
                    }
                }
                _ => return Err(malformed()),
            },
            other => return Err(PacketError::UnknownInstruction(other)),
        })
    }

    /// Appends this instruction's packet to `out`.
    pub fn encode_into(&self, out: &mut Vec<u8>) -> Result<(), PacketError> {
        let mut params = [0u8; MAX_PARAMS + 2];
        let (id, code, n_params) = match *self {
            Self::Ping { id } => (id, instr::PING, 0),
            Self::Action { id } => (id, instr::ACTION, 0),
            Self::Reset { id } => (id, instr::RESET, 0),
            Self::ResetState { id } => (id, instr::RESET_STATE, 0),
            Self::Read { id, addr, len } => {
                params[..2].copy_from_slice(&[addr, len]);
                (id, instr::READ, 2)
            }
            Self::Write { id, addr, data } | Self::RegWrite { id, addr, data } => {
                let code = if matches!(self, Self::Write { .. }) {
                    instr::WRITE
                } else {
                    instr::REG_WRITE
                };
                (id, code, fill(&mut params, &[addr], data)?)
            }
            Self::OffsetCalibration { id, position } => {
                params[..2].copy_from_slice(&position);
                (id, instr::OFFSET_CALIBRATION, 2)
            }
            Self::SyncRead { addr, len, ids } => (
                BROADCAST_ID,
                instr::SYNC_READ,
                fill(&mut params, &[addr, len], ids)?,
            ),
            Self::SyncWrite { addr, len, entries } => {
                if len == 0 || entries.len() % (usize::from(len) + 1) != 0 {
                    return Err(PacketError::MalformedParams {
                        instr: instr::SYNC_WRITE,
                        n_params: entries.len() + 2,
                    });
                }
                (
                    BROADCAST_ID,
                    instr::SYNC_WRITE,
                    fill(&mut params, &[addr, len], entries)?,
                )
            }
        };
        encode_instruction_into(out, id, code, &params[..n_params])
    }

    /// The ID byte this instruction is addressed to (broadcast for SYNC_*).
    pub fn id(&self) -> u8 {
        match *self {
            Self::Ping { id }
            | Self::Read { id, .. }
            | Self::Write { id, .. }
            | Self::RegWrite { id, .. }
            | Self::Action { id }
            | Self::Reset { id }
            | Self::ResetState { id }
            | Self::OffsetCalibration { id, .. } => id,
            Self::SyncRead { .. } | Self::SyncWrite { .. } => BROADCAST_ID,
        }
    }
}

fn fill(params: &mut [u8], head: &[u8], tail: &[u8]) -> Result<usize, PacketError> {
    let n_params = head.len() + tail.len();
    if n_params > MAX_PARAMS {
        return Err(PacketError::TooLong { n_params });
    }
    params[..head.len()].copy_from_slice(head);
    params[head.len()..n_params].copy_from_slice(tail);
    Ok(n_params)
}

/// Iterates a SYNC_WRITE's flattened entries as `(id, data)` pairs.
pub fn sync_write_entries(len: u8, entries: &[u8]) -> impl Iterator<Item = (u8, &[u8])> {
    let stride = usize::from(len) + 1;
    entries
        .chunks_exact(stride.max(1))
        .map(|chunk| (chunk[0], &chunk[1..]))
}

/// One well-formed packet (checksum verified). `code` is the instruction for host→servo frames
/// and the ERROR byte for servo→host frames.
#[derive(Clone, PartialEq, Eq)]
pub struct Frame {
    /// ID byte.
    pub id: u8,
    /// Instruction code or ERROR byte.
    pub code: u8,
    n_params: u8,
    params: [u8; MAX_PARAMS],
}

impl Frame {
    /// Parameter (instruction) or data (status) bytes.
    pub fn params(&self) -> &[u8] {
        &self.params[..usize::from(self.n_params)]
    }

    /// The ERROR byte of a status frame.
    pub fn error(&self) -> ErrorFlags {
        ErrorFlags::from_bits(self.code)
    }

    /// Total bytes this frame occupied on the wire.
    pub fn wire_len(&self) -> usize {
        usize::from(self.n_params) + STATUS_OVERHEAD
    }
}

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Frame")
            .field("id", &self.id)
            .field("code", &self.code)
            .field("params", &self.params())
            .finish()
    }
}

/// Which side's packets a [`Receiver`] parses; the two differ in the IDs and codes allowed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Status packets from servos (ID ≤ 0xFD, ERROR ≤ 0x7F), as the SDK's `rxPacket` checks.
    FromServos,
    /// Instruction packets from the host (ID ≤ 0xFE).
    FromHost,
}

/// A rejected frame; the receiver has already dropped one byte and will resynchronise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum RxError {
    /// The checksum did not match.
    #[error("checksum mismatch from id {id}: expected 0x{expected:02X}, got 0x{got:02X}")]
    ChecksumMismatch {
        /// ID byte of the rejected frame.
        id: u8,
        /// Checksum computed over the received bytes.
        expected: u8,
        /// Checksum byte received.
        got: u8,
    },
    /// LENGTH was below 2 or above 250.
    #[error("bad length byte {length} from id {id}")]
    BadLength {
        /// ID byte.
        id: u8,
        /// LENGTH byte.
        length: u8,
    },
}

/// Capacity kept in the receive buffer; garbage beyond it is dropped.
const RECEIVER_CAPACITY: usize = 4096;

/// Streaming packet parser implementing the SDK's resynchronisation rules (docs/hardware.md, Frames):
/// search `FF FF`, reject impossible IDs/lengths/error bytes by dropping one byte, verify the
/// checksum, never panic on any input.
#[derive(Debug, Clone)]
pub struct Receiver {
    direction: Direction,
    buf: Vec<u8>,
    start: usize,
    discarded: u64,
}

impl Receiver {
    /// A receiver for packets travelling in `direction`.
    pub fn new(direction: Direction) -> Self {
        Self {
            direction,
            buf: Vec::with_capacity(RECEIVER_CAPACITY),
            start: 0,
            discarded: 0,
        }
    }

    /// Appends received bytes (keeping at most the newest 4 KiB pending).
    pub fn push(&mut self, bytes: &[u8]) {
        if self.start > 0 {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        let mut bytes = bytes;
        if bytes.len() > RECEIVER_CAPACITY {
            let skip = bytes.len() - RECEIVER_CAPACITY;
            self.discarded += skip as u64;
            bytes = &bytes[skip..];
        }
        let overflow = (self.buf.len() + bytes.len()).saturating_sub(RECEIVER_CAPACITY);
        if overflow > 0 {
            self.buf.drain(..overflow);
            self.discarded += overflow as u64;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// Drops everything buffered.
    pub fn clear(&mut self) {
        self.discarded += (self.buf.len() - self.start) as u64;
        self.buf.clear();
        self.start = 0;
    }

    /// Bytes dropped so far while resynchronising.
    pub fn discarded(&self) -> u64 {
        self.discarded
    }

    /// Bytes buffered but not yet consumed.
    pub fn pending(&self) -> usize {
        self.buf.len() - self.start
    }

    /// The next complete frame, a rejected frame, or `None` when more bytes are needed.
    pub fn next_frame(&mut self) -> Option<Result<Frame, RxError>> {
        self.scan(false)
    }

    /// Like [`Self::next_frame`], but treats the input as finished: an incomplete frame at
    /// the end is skipped (one byte at a time) so later complete frames are still found.
    pub fn next_frame_final(&mut self) -> Option<Result<Frame, RxError>> {
        self.scan(true)
    }

    fn drop_bytes(&mut self, n: usize) {
        let n = n.min(self.pending());
        self.start += n;
        self.discarded += n as u64;
    }

    fn scan(&mut self, end_of_input: bool) -> Option<Result<Frame, RxError>> {
        loop {
            let pending = &self.buf[self.start..];
            let Some(header_at) = pending.windows(2).position(|pair| pair == HEADER) else {
                // Keep a trailing 0xFF: it may be the first half of a header.
                let keep = usize::from(pending.last() == Some(&0xFF) && !end_of_input);
                let n_drop = pending.len() - keep;
                self.drop_bytes(n_drop);
                return None;
            };
            self.drop_bytes(header_at);
            let pending = &self.buf[self.start..];
            if pending.len() < 4 {
                if end_of_input {
                    let n = pending.len();
                    self.drop_bytes(n);
                }
                return None;
            }
            let id = pending[2];
            let length = pending[3];
            let max_id = match self.direction {
                Direction::FromServos => 0xFD,
                Direction::FromHost => BROADCAST_ID,
            };
            if id > max_id {
                self.drop_bytes(1);
                continue;
            }
            if !(2..=MAX_LENGTH).contains(&length) {
                self.drop_bytes(1);
                return Some(Err(RxError::BadLength { id, length }));
            }
            let total = usize::from(length) + 4;
            if pending.len() < 5 {
                if end_of_input {
                    self.drop_bytes(1);
                    continue;
                }
                return None;
            }
            let code = pending[4];
            if self.direction == Direction::FromServos && code > 0x7F {
                self.drop_bytes(1);
                continue;
            }
            if pending.len() < total {
                if end_of_input {
                    self.drop_bytes(1);
                    continue;
                }
                return None;
            }
            let expected = checksum(&pending[2..total - 1]);
            let got = pending[total - 1];
            if expected != got {
                self.drop_bytes(1);
                return Some(Err(RxError::ChecksumMismatch { id, expected, got }));
            }
            let n_params = usize::from(length) - 2;
            let mut frame = Frame {
                id,
                code,
                n_params: n_params as u8,
                params: [0; MAX_PARAMS],
            };
            frame.params[..n_params].copy_from_slice(&pending[5..5 + n_params]);
            self.start += total;
            return Some(Ok(frame));
        }
    }
}

#[cfg(test)]
pub(crate) mod tests;
