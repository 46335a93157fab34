//! A captured picture: planar I420 (BT.709, limited range) with its capture time and counter.

/// One I420 picture; the planes are tightly packed (`y` stride = width, chroma = width / 2).
#[derive(Debug, Clone, PartialEq)]
pub struct I420Frame {
    /// Width, pixels (even).
    pub width: usize,
    /// Height, pixels (even).
    pub height: usize,
    /// Luma, `width × height`.
    pub y: Vec<u8>,
    /// Cb, `width/2 × height/2`.
    pub u: Vec<u8>,
    /// Cr, `width/2 × height/2`.
    pub v: Vec<u8>,
    /// Capture time, µs since the Unix epoch.
    pub stamp_us: u64,
    /// Frame counter of the camera.
    pub counter: u32,
}

impl I420Frame {
    /// A black frame.
    pub fn new(width: usize, height: usize) -> Self {
        let chroma = (width / 2) * (height / 2);
        Self {
            width,
            height,
            y: vec![16; width * height],
            u: vec![128; chroma],
            v: vec![128; chroma],
            stamp_us: 0,
            counter: 0,
        }
    }

    /// Writes the frame stamp (capture time and counter) into the top-left of the view starting
    /// at column `x0` that is `view_width` wide, and greys the chroma under it.
    pub fn embed_stamp(&mut self, view_width: usize) {
        let stamp = asha_protocol::stamp::FrameStamp {
            stamp_us: self.stamp_us,
            counter: self.counter,
        };
        let strip = asha_protocol::stamp::strip_height(view_width, self.height);
        if !asha_protocol::stamp::embed(&mut self.y, self.width, view_width, self.height, stamp) {
            return;
        }
        let chroma_width = self.width / 2;
        let strip_width = (view_width / 2).min(asha_protocol::stamp::MAX_BLOCKS_PER_ROW * 8);
        for row in 0..strip / 2 {
            let start = row * chroma_width;
            self.u[start..start + strip_width].fill(128);
            self.v[start..start + strip_width].fill(128);
        }
    }

    /// Reads the stamp back from the view of width `view_width` at the left edge.
    pub fn read_stamp(&self, view_width: usize) -> Option<asha_protocol::stamp::FrameStamp> {
        asha_protocol::stamp::read(asha_protocol::stamp::Luma {
            data: &self.y,
            stride: self.width,
            width: view_width,
            height: self.height,
        })
    }
}

/// One depth picture of the left view: millimetres, 0 = no reading.
#[derive(Debug, Clone, PartialEq)]
pub struct DepthFrame {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// `width × height` samples, row-major.
    pub mm: Vec<u16>,
    /// Capture time, µs since the Unix epoch.
    pub stamp_us: u64,
}
