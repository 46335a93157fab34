//! Tests of the views, rendered to a string and to ratatui's test backend.

use ratatui::Terminal;
use ratatui::backend::TestBackend;

use super::*;

fn view() -> StationView {
    StationView {
        robot: "asha".into(),
        link: LinkState::Up,
        mode: Some("teleop".into()),
        pilot: Some("station-1".into()),
        in_control: true,
        refusal: None,
        faults: vec!["overheat: R_elbow at 71 C".into()],
        sent_hz: vec![("trackers", 120.0), ("pedals", 100.0)],
        received_hz: vec![("status", 10.0)],
        rtt_ms: Some(0.42),
        offset_ms: Some(-3.0),
        one_way_ms: None,
        haptics: HapticFrame {
            left: [0.5; 5],
            right: [0.0; 5],
            fresh: true,
        },
        pressure_g: Some([[410.0; 5], [0.0; 5]]),
        bridge: Some((10, 2)),
        losses: 1,
        log: vec!["WARN link to robot asha lost".into()],
        video: Vec::new(),
        audio: None,
        grasp: None,
    }
}

#[test]
fn summary_line_shows_the_robots_grasps() {
    use asha_protocol::robot_to_operator::{
        Grasp3d, GraspDetection, GraspDetections, GraspDetectorInfo, ImageSize,
    };
    let grasp = GraspDetections {
        header: asha_protocol::Header::new(1, 1_765_000_000_000_000),
        camera: "head_stereo".into(),
        frame_stamp_us: 1_765_000_000_000_000,
        frame_seq: 3,
        image: ImageSize {
            width: 640,
            height: 360,
        },
        grasps: vec![GraspDetection {
            corners: [[0.0; 2]; 4],
            center: [10.0, 10.0],
            angle_rad: 0.0,
            width_px: 10.0,
            length_px: 20.0,
            quality: 0.874,
            grasp_3d: None,
            grasp_robot: Some(Grasp3d {
                frame: "base_link".into(),
                position_m: [0.5, -0.1, 1.2],
                closing_axis: [0.0, 1.0, 0.0],
                approach_axis: [1.0, 0.0, 0.0],
                opening_m: 0.05,
            }),
        }],
        detector: GraspDetectorInfo {
            weights: "w.safetensors".into(),
            inference_ms: 41.6,
        },
    };
    let view = StationView {
        grasp: Some(grasp_line(&grasp)),
        ..view()
    };
    assert!(
        summary_line(&view).ends_with(
            " grasp=\"1 grasps on head_stereo, best 0.87 at 0.50,-0.10,1.20 m (base_link), 42 ms\""
        ),
        "{}",
        summary_line(&view)
    );
}

#[test]
fn summary_line_shows_audio_buffer_and_loss() {
    let view = StationView {
        audio: Some("mic sent 50, robot audio buffer 2 lost 1.0% (1 fec, 0 rejected)".into()),
        ..view()
    };
    assert!(
        summary_line(&view).ends_with(
            " audio=\"mic sent 50, robot audio buffer 2 lost 1.0% (1 fec, 0 rejected)\""
        ),
        "{}",
        summary_line(&view)
    );
}

#[test]
fn summary_line_snapshot() {
    expect_test::expect![[r#"link=up mode=teleop control=yes rtt=0.4ms offset=-3.0ms one_way=- sent[trackers=120 pedals=100] recv[status=10] losses=1 bridge_ok=10 bridge_rejected=2 faults=1"#]]
        .assert_eq(&summary_line(&view()));
}

#[test]
fn lost_link_shows_in_the_summary() {
    let view = StationView {
        link: LinkState::RobotGone,
        ..view()
    };
    assert!(summary_line(&view).starts_with("link=lost"));
}

#[test]
fn live_view_shows_link_pressure_and_faults() {
    let mut terminal = Terminal::new(TestBackend::new(80, 30)).unwrap();
    terminal.draw(|frame| draw(frame, &view())).unwrap();
    let buffer = terminal.backend().buffer();
    let text: String = (0..buffer.area.height)
        .map(|y| {
            (0..buffer.area.width)
                .map(|x| buffer[(x, y)].symbol().to_owned())
                .collect::<String>()
                + "\n"
        })
        .collect();
    assert!(text.contains("link up"), "{text}");
    assert!(text.contains("index 50% 410 g"), "{text}");
    assert!(text.contains("overheat"), "{text}");
    assert!(text.contains("trackers 120 Hz"), "{text}");
    assert!(text.contains("link to robot asha lost"), "{text}");
}

#[test]
fn ansi_colours_are_stripped_from_log_lines() {
    assert_eq!(strip_ansi("\u{1b}[33m WARN\u{1b}[0m lost"), " WARN lost");
}

#[test]
fn a_zero_size_terminal_gets_the_summaries_instead_of_the_live_view() {
    assert!(!fits((0, 0)));
    assert!(!fits((80, 0)));
    assert!(!fits((0, 24)));
    assert!(fits((80, 24)));
}
