//! A V4L2 (UVC) camera, e.g. a ZED mini's side-by-side YUYV stream: open the device node,
//! check the configured mode is one it offers (the error names the device and lists its
//! modes), set format and frame rate, stream through memory-mapped buffers, and convert each
//! frame to I420 with its capture time from the driver's buffer timestamp.
//!
//! Device I/O only: the conversion, the mode choice and the timestamp mapping are the pure
//! functions of [`super::yuyv`]. Blocking waits use `poll` with a short timeout, so the
//! capture thread still sees the camera's stop flag.
//!
//! ```text
//! open(O_RDWR|O_NONBLOCK) → QUERYCAP (capture + streaming) → ENUM_FMT/FRAMESIZES/FRAMEINTERVALS
//!   → S_FMT YUYV w×h → S_PARM 1/fps → REQBUFS 4 × MMAP → QUERYBUF + mmap + QBUF each → STREAMON
//! per frame: poll(POLLIN, 100 ms) → DQBUF → YUYV → I420 (+ stamp) → QBUF
//! drop: STREAMOFF, munmap, close
//! ```

#![allow(unsafe_code)]

mod sys;

use std::fs::File;
use std::os::fd::AsRawFd as _;
use std::os::unix::fs::OpenOptionsExt as _;
use std::path::Path;
use std::sync::Arc;

use super::frame::I420Frame;
use super::source::{Capture, CaptureError};
use super::yuyv::{self, DeviceMode, Interval, YUYV};
use crate::clock::Clock;
use crate::media::settings::CameraSettings;

/// Buffers queued in the driver.
const BUFFERS: u32 = 4;
/// How long one wait for a frame lasts before the caller may look at its stop flag.
const POLL_MS: i32 = 100;

/// One memory-mapped driver buffer.
struct Mapped {
    ptr: *mut libc::c_void,
    len: usize,
}

/// An open, streaming V4L2 camera.
pub struct V4l2Capture {
    camera: String,
    device: String,
    file: File,
    buffers: Vec<Mapped>,
    stride: usize,
    view_width: usize,
    clock: Arc<dyn Clock>,
    counter: u32,
    streaming: bool,
}

// SAFETY: the mapped buffers belong to this value alone (the pointers are never shared), and
// the device file descriptor may be used from any thread.
unsafe impl Send for V4l2Capture {}

fn io_error(camera: &str, device: &str, what: &str, error: std::io::Error) -> CaptureError {
    CaptureError::Device {
        camera: camera.to_owned(),
        device: device.to_owned(),
        message: format!("{what}: {error}"),
    }
}

fn text(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

/// Every (pixel format, size, rates) the device offers.
fn enumerate_modes(fd: i32) -> Vec<DeviceMode> {
    let mut modes = Vec::new();
    for format_idx in 0..64 {
        let mut desc: sys::FmtDesc = sys::zeroed();
        desc.index = format_idx;
        desc.type_ = sys::BUF_TYPE_VIDEO_CAPTURE;
        if sys::ioctl(fd, sys::VIDIOC_ENUM_FMT, &mut desc).is_err() {
            break;
        }
        for size_idx in 0..64 {
            let mut size: sys::FrmSizeEnum = sys::zeroed();
            size.index = size_idx;
            size.pixel_format = desc.pixelformat;
            if sys::ioctl(fd, sys::VIDIOC_ENUM_FRAMESIZES, &mut size).is_err() {
                break;
            }
            // Stepwise sizes: list the largest (its ends are what a user can ask for).
            let (width, height) = if size.type_ == sys::FRMSIZE_TYPE_DISCRETE {
                (size.size[0], size.size[1])
            } else {
                (size.size[1], size.size[4])
            };
            let mut intervals = Vec::new();
            for ival_idx in 0..32 {
                let mut ival: sys::FrmIvalEnum = sys::zeroed();
                ival.index = ival_idx;
                ival.pixel_format = desc.pixelformat;
                ival.width = width;
                ival.height = height;
                if sys::ioctl(fd, sys::VIDIOC_ENUM_FRAMEINTERVALS, &mut ival).is_err() {
                    break;
                }
                intervals.push(Interval {
                    numerator: ival.interval[0],
                    denominator: ival.interval[1],
                });
                if ival.type_ != sys::FRMIVAL_TYPE_DISCRETE {
                    // Stepwise: min and max interval.
                    intervals.push(Interval {
                        numerator: ival.interval[2],
                        denominator: ival.interval[3],
                    });
                    break;
                }
            }
            modes.push(DeviceMode {
                pixel_format: desc.pixelformat,
                width,
                height,
                intervals,
            });
            if size.type_ != sys::FRMSIZE_TYPE_DISCRETE {
                break;
            }
        }
    }
    modes
}

impl V4l2Capture {
    /// Opens `device` for `camera` and starts streaming its configured mode.
    pub fn open(
        camera: &CameraSettings,
        device: &Path,
        clock: Arc<dyn Clock>,
    ) -> Result<V4l2Capture, CaptureError> {
        let name = camera.name.clone();
        let device_text = device.display().to_string();
        let fail = |what: &str, error| io_error(&name, &device_text, what, error);
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(device)
            .map_err(|error| {
                if error.kind() == std::io::ErrorKind::NotFound {
                    CaptureError::DeviceMissing {
                        camera: name.clone(),
                        device: device_text.clone(),
                    }
                } else {
                    fail("opening", error)
                }
            })?;
        let fd = file.as_raw_fd();
        let mut capability: sys::Capability = sys::zeroed();
        sys::ioctl(fd, sys::VIDIOC_QUERYCAP, &mut capability)
            .map_err(|error| fail("not a V4L2 device (VIDIOC_QUERYCAP)", error))?;
        let caps = if capability.capabilities & sys::CAP_DEVICE_CAPS != 0 {
            capability.device_caps
        } else {
            capability.capabilities
        };
        if caps & sys::CAP_VIDEO_CAPTURE == 0 || caps & sys::CAP_STREAMING == 0 {
            return Err(CaptureError::Device {
                camera: name.clone(),
                device: device_text.clone(),
                message: format!(
                    "{} ({}) cannot stream video capture (capabilities {caps:#010x})",
                    text(&capability.card),
                    text(&capability.driver)
                ),
            });
        }
        let (width, height) = (u32::from(camera.width), u32::from(camera.height));
        let modes = enumerate_modes(fd);
        let interval = yuyv::select_mode(&modes, width, height, camera.fps).map_err(|error| {
            CaptureError::Device {
                camera: name.clone(),
                device: device_text.clone(),
                message: format!(
                    "{} ({}): {error}",
                    text(&capability.card),
                    text(&capability.driver)
                ),
            }
        })?;

        let mut format: sys::Format = sys::zeroed();
        format.type_ = sys::BUF_TYPE_VIDEO_CAPTURE;
        format.pix.width = width;
        format.pix.height = height;
        format.pix.pixelformat = YUYV;
        format.pix.field = sys::FIELD_NONE;
        sys::ioctl(fd, sys::VIDIOC_S_FMT, &mut format)
            .map_err(|error| fail("setting the format (VIDIOC_S_FMT)", error))?;
        if format.pix.width != width
            || format.pix.height != height
            || format.pix.pixelformat != YUYV
        {
            return Err(CaptureError::Device {
                camera: name.clone(),
                device: device_text.clone(),
                message: format!(
                    "asked for YUYV {width}x{height}, the driver set {} {}x{}",
                    yuyv::fourcc_text(format.pix.pixelformat),
                    format.pix.width,
                    format.pix.height
                ),
            });
        }
        let stride = (format.pix.bytesperline as usize).max(2 * width as usize);

        let mut parm: sys::StreamParm = sys::zeroed();
        parm.type_ = sys::BUF_TYPE_VIDEO_CAPTURE;
        parm.capture.timeperframe_numerator = interval.numerator;
        parm.capture.timeperframe_denominator = interval.denominator;
        sys::ioctl(fd, sys::VIDIOC_S_PARM, &mut parm)
            .map_err(|error| fail("setting the frame rate (VIDIOC_S_PARM)", error))?;

        let mut request: sys::RequestBuffers = sys::zeroed();
        request.count = BUFFERS;
        request.type_ = sys::BUF_TYPE_VIDEO_CAPTURE;
        request.memory = sys::MEMORY_MMAP;
        sys::ioctl(fd, sys::VIDIOC_REQBUFS, &mut request)
            .map_err(|error| fail("requesting buffers (VIDIOC_REQBUFS)", error))?;
        let mut capture = V4l2Capture {
            camera: name.clone(),
            device: device_text.clone(),
            file,
            buffers: Vec::new(),
            stride,
            view_width: camera.left_view().0,
            clock,
            counter: 0,
            streaming: false,
        };
        for index in 0..request.count {
            let mut buffer: sys::Buffer = sys::zeroed();
            buffer.index = index;
            buffer.type_ = sys::BUF_TYPE_VIDEO_CAPTURE;
            buffer.memory = sys::MEMORY_MMAP;
            sys::ioctl(fd, sys::VIDIOC_QUERYBUF, &mut buffer)
                .map_err(|error| capture.error("querying a buffer (VIDIOC_QUERYBUF)", error))?;
            let len = buffer.length as usize;
            // SAFETY: maps `len` bytes of the device at the offset the driver gave for this
            // buffer; the mapping is unmapped in Drop and only read while dequeued.
            let ptr = unsafe {
                libc::mmap(
                    std::ptr::null_mut(),
                    len,
                    libc::PROT_READ | libc::PROT_WRITE,
                    libc::MAP_SHARED,
                    fd,
                    buffer.m_offset as libc::off_t,
                )
            };
            if ptr == libc::MAP_FAILED {
                return Err(capture.error("mapping a buffer", std::io::Error::last_os_error()));
            }
            capture.buffers.push(Mapped { ptr, len });
            sys::ioctl(fd, sys::VIDIOC_QBUF, &mut buffer)
                .map_err(|error| capture.error("queueing a buffer (VIDIOC_QBUF)", error))?;
        }
        let mut kind = sys::BUF_TYPE_VIDEO_CAPTURE as i32;
        sys::ioctl(fd, sys::VIDIOC_STREAMON, &mut kind)
            .map_err(|error| capture.error("starting the stream (VIDIOC_STREAMON)", error))?;
        capture.streaming = true;
        tracing::info!(
            camera = %capture.camera,
            device = %capture.device,
            card = %text(&capability.card),
            fps = interval.fps(),
            "v4l2 camera streaming YUYV {width}x{height}"
        );
        Ok(capture)
    }

    fn error(&self, what: &str, error: std::io::Error) -> CaptureError {
        io_error(&self.camera, &self.device, what, error)
    }
}

fn monotonic_us() -> u64 {
    let mut now = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `now` is a valid timespec for the call to fill.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut now) };
    now.tv_sec as u64 * 1_000_000 + now.tv_nsec as u64 / 1000
}

impl Capture for V4l2Capture {
    fn next(&mut self, frame: &mut I420Frame) -> Result<bool, CaptureError> {
        let fd = self.file.as_raw_fd();
        let mut poll = libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd.
        let ready = unsafe { libc::poll(&mut poll, 1, POLL_MS) };
        if ready < 0 {
            let error = std::io::Error::last_os_error();
            if error.kind() == std::io::ErrorKind::Interrupted {
                return Ok(false);
            }
            return Err(self.error("waiting for a frame (poll)", error));
        }
        if ready == 0 {
            return Ok(false);
        }
        if poll.revents & (libc::POLLERR | libc::POLLHUP | libc::POLLNVAL) != 0
            && poll.revents & libc::POLLIN == 0
        {
            return Err(CaptureError::Device {
                camera: self.camera.clone(),
                device: self.device.clone(),
                message: "the device stopped streaming (unplugged?)".to_owned(),
            });
        }
        let mut buffer: sys::Buffer = sys::zeroed();
        buffer.type_ = sys::BUF_TYPE_VIDEO_CAPTURE;
        buffer.memory = sys::MEMORY_MMAP;
        if let Err(error) = sys::ioctl(fd, sys::VIDIOC_DQBUF, &mut buffer) {
            if error.kind() == std::io::ErrorKind::WouldBlock {
                return Ok(false);
            }
            return Err(self.error("dequeueing a frame (VIDIOC_DQBUF)", error));
        }
        let (now_mono, now_wall) = (monotonic_us(), self.clock.wall_us());
        let converted = match self.buffers.get(buffer.index as usize) {
            Some(mapped) if buffer.flags & sys::BUF_FLAG_ERROR == 0 => {
                let used = (buffer.bytesused as usize).min(mapped.len);
                // SAFETY: the buffer is dequeued (the driver does not write it until QBUF) and
                // `used` is within its mapping.
                let bytes = unsafe { std::slice::from_raw_parts(mapped.ptr.cast::<u8>(), used) };
                yuyv::yuyv_to_i420(bytes, self.stride, frame).map_err(|error| {
                    CaptureError::Device {
                        camera: self.camera.clone(),
                        device: self.device.clone(),
                        message: format!("frame {}: {error}", buffer.sequence),
                    }
                })
            }
            Some(_) => Err(CaptureError::Device {
                camera: self.camera.clone(),
                device: self.device.clone(),
                message: format!("frame {} flagged corrupt by the driver", buffer.sequence),
            }),
            None => Err(CaptureError::Device {
                camera: self.camera.clone(),
                device: self.device.clone(),
                message: format!("driver returned unknown buffer {}", buffer.index),
            }),
        };
        let stamp_us =
            if buffer.flags & sys::BUF_FLAG_TIMESTAMP_MASK == sys::BUF_FLAG_TIMESTAMP_MONOTONIC {
                let buffer_us =
                    buffer.timestamp.tv_sec as u64 * 1_000_000 + buffer.timestamp.tv_usec as u64;
                yuyv::driver_stamp_to_wall(buffer_us, now_mono, now_wall)
            } else {
                now_wall
            };
        sys::ioctl(fd, sys::VIDIOC_QBUF, &mut buffer)
            .map_err(|error| self.error("requeueing a frame (VIDIOC_QBUF)", error))?;
        converted?;
        self.counter = self.counter.wrapping_add(1);
        frame.counter = self.counter;
        frame.stamp_us = stamp_us;
        frame.embed_stamp(self.view_width);
        Ok(true)
    }

    fn scene(&self) -> Option<super::pattern::PatternScene> {
        None
    }
}

impl Drop for V4l2Capture {
    fn drop(&mut self) {
        if self.streaming {
            let mut kind = sys::BUF_TYPE_VIDEO_CAPTURE as i32;
            let _ = sys::ioctl(self.file.as_raw_fd(), sys::VIDIOC_STREAMOFF, &mut kind);
        }
        for mapped in self.buffers.drain(..) {
            // SAFETY: unmaps exactly the mapping made in `open`, once.
            unsafe { libc::munmap(mapped.ptr, mapped.len) };
        }
    }
}

#[cfg(test)]
mod tests;
