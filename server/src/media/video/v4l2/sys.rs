//! The few V4L2 structures and ioctl numbers the capture needs, as `linux/videodev2.h`
//! defines them for 64-bit Linux (the sizes are checked at compile time against the kernel
//! ABI). Written out by hand so the build needs no kernel headers, bindgen or libclang.

#![allow(unsafe_code)]

/// `V4L2_BUF_TYPE_VIDEO_CAPTURE`.
pub(super) const BUF_TYPE_VIDEO_CAPTURE: u32 = 1;
/// `V4L2_MEMORY_MMAP`.
pub(super) const MEMORY_MMAP: u32 = 1;
/// `V4L2_FIELD_NONE` (progressive).
pub(super) const FIELD_NONE: u32 = 1;
/// `V4L2_CAP_VIDEO_CAPTURE`.
pub(super) const CAP_VIDEO_CAPTURE: u32 = 0x0000_0001;
/// `V4L2_CAP_STREAMING`.
pub(super) const CAP_STREAMING: u32 = 0x0400_0000;
/// `V4L2_CAP_DEVICE_CAPS`: `device_caps` is valid.
pub(super) const CAP_DEVICE_CAPS: u32 = 0x8000_0000;
/// `V4L2_FRMSIZE_TYPE_DISCRETE`.
pub(super) const FRMSIZE_TYPE_DISCRETE: u32 = 1;
/// `V4L2_FRMIVAL_TYPE_DISCRETE`.
pub(super) const FRMIVAL_TYPE_DISCRETE: u32 = 1;
/// `V4L2_BUF_FLAG_TIMESTAMP_MASK`.
pub(super) const BUF_FLAG_TIMESTAMP_MASK: u32 = 0x0000_e000;
/// `V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC`.
pub(super) const BUF_FLAG_TIMESTAMP_MONOTONIC: u32 = 0x0000_2000;
/// `V4L2_BUF_FLAG_ERROR`: the frame is corrupt (still dequeued).
pub(super) const BUF_FLAG_ERROR: u32 = 0x0000_0040;

#[repr(C)]
#[derive(Clone, Copy)]
pub(super) struct Capability {
    pub(super) driver: [u8; 16],
    pub(super) card: [u8; 32],
    pub(super) bus_info: [u8; 32],
    pub(super) version: u32,
    pub(super) capabilities: u32,
    pub(super) device_caps: u32,
    pub(super) reserved: [u32; 3],
}

#[repr(C)]
#[derive(Clone, Copy)]
pub(super) struct FmtDesc {
    pub(super) index: u32,
    pub(super) type_: u32,
    pub(super) flags: u32,
    pub(super) description: [u8; 32],
    pub(super) pixelformat: u32,
    pub(super) mbus_code: u32,
    pub(super) reserved: [u32; 3],
}

#[repr(C)]
#[derive(Clone, Copy)]
pub(super) struct FrmSizeEnum {
    pub(super) index: u32,
    pub(super) pixel_format: u32,
    pub(super) type_: u32,
    /// Discrete: `[width, height, ..]`; stepwise: min/max/step width, min/max/step height.
    pub(super) size: [u32; 6],
    pub(super) reserved: [u32; 2],
}

#[repr(C)]
#[derive(Clone, Copy)]
pub(super) struct FrmIvalEnum {
    pub(super) index: u32,
    pub(super) pixel_format: u32,
    pub(super) width: u32,
    pub(super) height: u32,
    pub(super) type_: u32,
    /// Discrete: `[numerator, denominator, ..]`; stepwise: min, max, step fractions.
    pub(super) interval: [u32; 6],
    pub(super) reserved: [u32; 2],
}

#[repr(C)]
#[derive(Clone, Copy)]
pub(super) struct PixFormat {
    pub(super) width: u32,
    pub(super) height: u32,
    pub(super) pixelformat: u32,
    pub(super) field: u32,
    pub(super) bytesperline: u32,
    pub(super) sizeimage: u32,
    pub(super) colorspace: u32,
    pub(super) priv_: u32,
    pub(super) flags: u32,
    pub(super) ycbcr_enc: u32,
    pub(super) quantization: u32,
    pub(super) xfer_func: u32,
}

/// `struct v4l2_format`: its union holds pointers (the overlay window), so it is 8-aligned.
#[repr(C)]
#[derive(Clone, Copy)]
pub(super) struct Format {
    pub(super) type_: u32,
    pub(super) pad: u32,
    pub(super) pix: PixFormat,
    pub(super) rest: [u8; 152],
    pub(super) align: [u64; 0],
}

#[repr(C)]
#[derive(Clone, Copy)]
pub(super) struct CaptureParm {
    pub(super) capability: u32,
    pub(super) capturemode: u32,
    pub(super) timeperframe_numerator: u32,
    pub(super) timeperframe_denominator: u32,
    pub(super) extendedmode: u32,
    pub(super) readbuffers: u32,
    pub(super) reserved: [u32; 4],
}

#[repr(C)]
#[derive(Clone, Copy)]
pub(super) struct StreamParm {
    pub(super) type_: u32,
    pub(super) capture: CaptureParm,
    pub(super) rest: [u8; 160],
}

#[repr(C)]
#[derive(Clone, Copy)]
pub(super) struct RequestBuffers {
    pub(super) count: u32,
    pub(super) type_: u32,
    pub(super) memory: u32,
    pub(super) capabilities: u32,
    pub(super) flags: u8,
    pub(super) reserved: [u8; 3],
}

#[repr(C)]
#[derive(Clone, Copy)]
pub(super) struct TimeCode {
    pub(super) type_: u32,
    pub(super) flags: u32,
    pub(super) frames: u8,
    pub(super) seconds: u8,
    pub(super) minutes: u8,
    pub(super) hours: u8,
    pub(super) userbits: [u8; 4],
}

/// `struct v4l2_buffer` on 64-bit Linux (88 bytes).
#[repr(C)]
#[derive(Clone, Copy)]
pub(super) struct Buffer {
    pub(super) index: u32,
    pub(super) type_: u32,
    pub(super) bytesused: u32,
    pub(super) flags: u32,
    pub(super) field: u32,
    pub(super) timestamp: libc::timeval,
    pub(super) timecode: TimeCode,
    pub(super) sequence: u32,
    pub(super) memory: u32,
    /// `m.offset` for MMAP buffers (the union is 8 bytes: `unsigned long userptr`).
    pub(super) m_offset: u64,
    pub(super) length: u32,
    pub(super) reserved2: u32,
    pub(super) request_fd: i32,
}

const _: () = {
    assert!(std::mem::size_of::<Capability>() == 104);
    assert!(std::mem::size_of::<FmtDesc>() == 64);
    assert!(std::mem::size_of::<FrmSizeEnum>() == 44);
    assert!(std::mem::size_of::<FrmIvalEnum>() == 52);
    assert!(std::mem::size_of::<Format>() == 208);
    assert!(std::mem::size_of::<StreamParm>() == 204);
    assert!(std::mem::size_of::<RequestBuffers>() == 20);
    assert!(std::mem::size_of::<Buffer>() == 88);
};

const fn ioc(dir: u64, nr: u64, size: usize) -> u64 {
    (dir << 30) | ((size as u64) << 16) | ((b'V' as u64) << 8) | nr
}
const fn iowr<T>(nr: u64) -> u64 {
    ioc(3, nr, std::mem::size_of::<T>())
}

pub(super) const VIDIOC_QUERYCAP: u64 = ioc(2, 0, std::mem::size_of::<Capability>());
pub(super) const VIDIOC_ENUM_FMT: u64 = iowr::<FmtDesc>(2);
pub(super) const VIDIOC_S_FMT: u64 = iowr::<Format>(5);
pub(super) const VIDIOC_REQBUFS: u64 = iowr::<RequestBuffers>(8);
pub(super) const VIDIOC_QUERYBUF: u64 = iowr::<Buffer>(9);
pub(super) const VIDIOC_QBUF: u64 = iowr::<Buffer>(15);
pub(super) const VIDIOC_DQBUF: u64 = iowr::<Buffer>(17);
pub(super) const VIDIOC_STREAMON: u64 = ioc(1, 18, std::mem::size_of::<i32>());
pub(super) const VIDIOC_STREAMOFF: u64 = ioc(1, 19, std::mem::size_of::<i32>());
pub(super) const VIDIOC_S_PARM: u64 = iowr::<StreamParm>(22);
pub(super) const VIDIOC_ENUM_FRAMESIZES: u64 = iowr::<FrmSizeEnum>(74);
pub(super) const VIDIOC_ENUM_FRAMEINTERVALS: u64 = iowr::<FrmIvalEnum>(75);

/// All-zero value of a plain-data V4L2 structure.
pub(super) fn zeroed<T: Copy>() -> T {
    // SAFETY: only instantiated with the repr(C) integer structures above, for which all-zero
    // bytes are a valid value.
    unsafe { std::mem::zeroed() }
}

/// `ioctl(fd, request, arg)`, retried on `EINTR`.
pub(super) fn ioctl<T>(fd: i32, request: u64, arg: &mut T) -> std::io::Result<()> {
    loop {
        // SAFETY: `arg` is a valid, exclusively borrowed structure of the size encoded in
        // `request` (the numbers above are built from the same types).
        let rc = unsafe { libc::ioctl(fd, request as _, std::ptr::from_mut(arg)) };
        if rc >= 0 {
            return Ok(());
        }
        let error = std::io::Error::last_os_error();
        if error.kind() != std::io::ErrorKind::Interrupted {
            return Err(error);
        }
    }
}
