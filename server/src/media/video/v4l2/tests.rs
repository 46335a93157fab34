//! Tests of the V4L2 source without a camera: the ioctl numbers against `videodev2.h`, and the
//! errors for a missing device and for a node that is not a camera.

use super::*;

#[test]
fn ioctl_numbers_match_the_kernel_headers() {
    // The values `linux/videodev2.h` gives on x86_64 and aarch64.
    assert_eq!(sys::VIDIOC_QUERYCAP, 0x8068_5600);
    assert_eq!(sys::VIDIOC_ENUM_FMT, 0xc040_5602);
    assert_eq!(sys::VIDIOC_S_FMT, 0xc0d0_5605);
    assert_eq!(sys::VIDIOC_REQBUFS, 0xc014_5608);
    assert_eq!(sys::VIDIOC_QUERYBUF, 0xc058_5609);
    assert_eq!(sys::VIDIOC_QBUF, 0xc058_560f);
    assert_eq!(sys::VIDIOC_DQBUF, 0xc058_5611);
    assert_eq!(sys::VIDIOC_STREAMON, 0x4004_5612);
    assert_eq!(sys::VIDIOC_STREAMOFF, 0x4004_5613);
    assert_eq!(sys::VIDIOC_S_PARM, 0xc0cc_5616);
    assert_eq!(sys::VIDIOC_ENUM_FRAMESIZES, 0xc02c_564a);
    assert_eq!(sys::VIDIOC_ENUM_FRAMEINTERVALS, 0xc034_564b);
}

fn camera() -> CameraSettings {
    CameraSettings {
        name: "head_stereo".to_owned(),
        source: crate::media::settings::CameraSource::V4l2 {
            device: "/dev/video0".into(),
        },
        width: 2560,
        height: 720,
        fps: 30.0,
        layout: asha_protocol::media::StereoLayout::SideBySide,
        bitrate_bps: 6_000_000,
        keyframe_interval_s: 2.0,
        encoder_threads: 2,
        slice_max_bytes: 20_000,
        depth_hz: 0.0,
        preview_hz: 5.0,
        preview_quality: 70,
    }
}

fn clock() -> Arc<dyn Clock> {
    Arc::new(crate::clock::SystemClock::new())
}

#[test]
fn a_missing_device_is_named() {
    let error = V4l2Capture::open(&camera(), Path::new("/dev/video-asha-missing"), clock())
        .err()
        .expect("no such device");
    assert!(
        matches!(error, CaptureError::DeviceMissing { .. }),
        "{error}"
    );
    assert_eq!(
        error.to_string(),
        "camera head_stereo: device /dev/video-asha-missing not found (is the camera plugged in?)"
    );
}

#[test]
fn a_node_that_is_not_a_camera_is_refused_with_its_name() {
    let path = std::env::temp_dir().join(format!("asha-v4l2-not-a-camera-{}", std::process::id()));
    std::fs::write(&path, b"not a camera").unwrap();
    for device in [Path::new("/dev/null"), path.as_path()] {
        let error = V4l2Capture::open(&camera(), device, clock())
            .err()
            .expect("not a camera");
        let text = error.to_string();
        assert!(text.contains("head_stereo"), "{text}");
        assert!(text.contains(&device.display().to_string()), "{text}");
        assert!(text.contains("not a V4L2 device"), "{text}");
    }
    let _ = std::fs::remove_file(&path);
}
