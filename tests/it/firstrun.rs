//! A newcomer's first hour (issue 19, <https://github.com/asha-robotics/asha/issues/19>): every
//! command the README and the programs print runs as printed, and errors and logs read clearly.

use std::time::Duration;

use asha_protocol::robot_to_operator::{RobotMode, Status};
use asha_tests::{Client, Proc};

const WAIT: Duration = Duration::from_secs(30);

fn workspace_root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the tests crate sits in the workspace")
        .to_owned()
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("asha-it-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// The words of the command after `marker` in `line`, with the program's name checked.
fn printed_command(line: &str, marker: &str, program: &str) -> Vec<String> {
    let (_, command) = line
        .split_once(marker)
        .unwrap_or_else(|| panic!("no {marker:?} in {line:?}"));
    let words: Vec<String> = command.split_whitespace().map(str::to_owned).collect();
    assert_eq!(words.first().map(String::as_str), Some(program), "{line}");
    words[1..].to_vec()
}

/// Standard error and output of a finished process, once it exits within `WAIT`.
fn finished(mut process: Proc) -> (std::process::ExitStatus, String) {
    let status = process.wait_exit(WAIT).expect("the process exits");
    (status, process.output())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_operator_line_the_no_operator_demo_prints_drives_the_robot() {
    let _serial = asha_tests::serial().await;
    let endpoint = asha_tests::free_endpoint();
    let robot = Proc::spawn(
        "asha-server",
        &[
            "demo",
            "--no-operator",
            "--listen",
            &endpoint,
            "--duration-s",
            "60",
        ],
    );
    let line = robot
        .wait_for_line("connect one with:", WAIT)
        .expect("the demo banner says how to connect an operator");
    let args = printed_command(&line, "connect one with: ", "asha-operator");
    assert!(
        robot
            .wait_for_line("asha-operator is ", Duration::from_secs(1))
            .is_some(),
        "the banner says where asha-operator is: {}",
        robot.output()
    );
    let observer = Client::connect(&endpoint, "firstrun-observer")
        .await
        .unwrap();
    let statuses = observer.subscribe::<Status>().await.unwrap();
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let mut station = Proc::spawn_as_user("asha-operator", &args, None);
    let teleop = statuses.wait_for(WAIT, |status| {
        status.mode == RobotMode::Teleop && status.pilot.as_deref() == Some("station-1")
    });
    assert!(
        teleop.is_some(),
        "the printed line drives the robot: {}",
        station.output()
    );
    let exit = station
        .terminate(Duration::from_secs(10))
        .expect("the station stops on SIGTERM");
    assert!(exit.success(), "{exit:?}: {}", station.output());
    let output = station.output();
    assert!(
        output.contains("no terminal for the live view") && output.contains("link=up"),
        "piped, the station prints summaries: {output}"
    );
    assert!(!output.contains('\u{1b}'), "no colour in a pipe: {output}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_readme_calibrate_line_captures_saves_and_sends() {
    let _serial = asha_tests::serial().await;
    let (_robot, endpoint) = asha_tests::start_demo_robot(60);
    // The README's line, run in a copy of the repository's config whose robot endpoint is this
    // test's (the shipped one is the demo's tcp/127.0.0.1:7447).
    let dir = temp_dir("calibrate");
    std::fs::create_dir_all(dir.join("config")).unwrap();
    let shipped = std::fs::read_to_string(workspace_root().join("config/operator.toml")).unwrap();
    let config = shipped.replace("tcp/127.0.0.1:7447", &endpoint);
    assert_ne!(config, shipped, "the shipped config connects to the demo");
    std::fs::write(dir.join("config/operator.toml"), config).unwrap();
    let readme = std::fs::read_to_string(workspace_root().join("README.md")).unwrap();
    let line = readme
        .lines()
        .find(|line| line.trim_start().starts_with("asha-operator calibrate"))
        .expect("the README shows the calibrate line");
    let line = line.split('#').next().unwrap_or(line);
    let args = printed_command(line, "", "asha-operator");
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let (exit, output) = finished(Proc::spawn_as_user("asha-operator", &args, Some(&dir)));
    assert!(exit.success(), "{exit:?}: {output}");
    assert!(
        output.contains("calibration: sent to robot asha-1"),
        "{output}"
    );
    let saved = std::fs::read(dir.join("calibration.json")).expect("calibration.json is written");
    let calibration: asha_protocol::operator_to_robot::Calibration =
        asha_protocol::decode(&saved).expect("a valid calibration");
    assert!(
        (calibration.left_arm_length_m - asha_operator::script::ARM_LENGTH_M).abs() < 0.01,
        "{calibration:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bench_runtime_runs_while_a_demo_holds_the_default_port() {
    let _serial = asha_tests::serial().await;
    // Hold 7447 as a running demo would (if something else holds it already, so much the better).
    let _held = std::net::TcpListener::bind("127.0.0.1:7447");
    let (exit, output) = finished(Proc::spawn(
        "asha-server",
        &["bench-runtime", "--duration-s", "1"],
    ));
    assert!(exit.success(), "{exit:?}: {output}");
    assert!(output.contains("\"ik_reports\""), "{output}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sim_bus_and_sim_maestro_say_what_they_emulate_and_where() {
    let dir = temp_dir("sim");
    let bus_link = dir.join("ttyBUS");
    let maestro_link = dir.join("ttyMAESTRO");
    let bus_path = bus_link.to_str().unwrap();
    let maestro_path = maestro_link.to_str().unwrap();
    let mut bus = Proc::spawn_as_user(
        "asha-server",
        &[
            "sim-bus", "--link", bus_path, "--series", "sts", "--ids", "1-3",
        ],
        None,
    );
    let mut maestro = Proc::spawn_as_user(
        "asha-server",
        &["sim-maestro", "--link", maestro_path],
        None,
    );
    let line = bus
        .wait_for_line("sim-bus:", WAIT)
        .unwrap_or_else(|| panic!("sim-bus prints its link: {}", bus.output()));
    assert!(
        line.contains("3 emulated sts servos, ids 1-3") && line.contains(bus_path),
        "{line}"
    );
    let line = maestro
        .wait_for_line("sim-maestro:", WAIT)
        .unwrap_or_else(|| panic!("sim-maestro prints its link: {}", maestro.output()));
    assert!(
        line.contains("Maestro") && line.contains(maestro_path),
        "{line}"
    );
    for process in [&mut bus, &mut maestro] {
        let exit = process.terminate(Duration::from_secs(10)).expect("stops");
        assert!(exit.success(), "{exit:?}: {}", process.output());
    }
}

/// Runs `program args` to its end and returns its one error line (exit status 1 checked).
fn one_error_line(program: &str, args: &[&str]) -> String {
    let (exit, output) = finished(Proc::spawn_as_user(program, args, None));
    assert_eq!(exit.code(), Some(1), "{output}");
    let lines: Vec<&str> = output
        .lines()
        .filter(|line| !line.trim().is_empty())
        .collect();
    assert_eq!(lines.len(), 1, "one line per error: {output}");
    assert!(lines[0].starts_with(&format!("{program}: ")), "{output}");
    lines[0].to_owned()
}

#[test]
fn a_missing_config_file_is_named_once() {
    let line = one_error_line(
        "asha-operator",
        &["run", "--config", "/nonexistent/operator.toml"],
    );
    assert_eq!(
        line.matches("No such file or directory").count(),
        1,
        "{line}"
    );
    assert!(line.contains("/nonexistent/operator.toml"), "{line}");
    let line = one_error_line(
        "asha-server",
        &["run", "--config", "/nonexistent/robot.toml"],
    );
    assert_eq!(
        line.matches("No such file or directory").count(),
        1,
        "{line}"
    );
    assert!(line.contains("/nonexistent/robot.toml"), "{line}");
}

#[test]
fn a_toml_error_is_one_line() {
    let dir = temp_dir("toml");
    let config = dir.join("operator.toml");
    std::fs::write(&config, "[robot]\nid = \n").unwrap();
    let line = one_error_line(
        "asha-operator",
        &["run", "--config", config.to_str().unwrap()],
    );
    assert!(line.contains("line 2"), "{line}");
}

#[test]
fn a_bad_flag_value_names_the_flag_as_typed() {
    let line = one_error_line("asha-operator", &["run", "--robot", "a/b", "--no-tui"]);
    assert!(line.contains("--robot \"a/b\""), "{line}");
    assert!(!line.contains("robot.id"), "{line}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_port_in_use_says_so_and_how_to_choose_another() {
    let _serial = asha_tests::serial().await;
    let held = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let endpoint = format!("tcp/{}", held.local_addr().unwrap());
    let line = one_error_line(
        "asha-server",
        &["demo", "--no-operator", "--listen", &endpoint],
    );
    assert!(line.contains("Address already in use"), "{line}");
    assert!(line.contains("--listen"), "{line}");
    assert!(
        !line.contains(".cargo") && !line.contains(".rs:"),
        "no source paths: {line}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_grasp_demo_logs_no_warning_and_no_colour_when_piped() {
    let _serial = asha_tests::serial().await;
    let endpoint = asha_tests::free_endpoint();
    let demo = Proc::spawn_as_user(
        "asha-server",
        &[
            "demo",
            "--listen",
            &endpoint,
            "--script",
            "grasp",
            "--duration-s",
            "12",
        ],
        None,
    );
    let (exit, output) = finished(demo);
    assert!(exit.success(), "{exit:?}: {output}");
    assert!(output.contains("mode soft_start -> teleop"), "{output}");
    assert!(!output.contains('\u{1b}'), "no colour in a pipe: {output}");
    // A loaded test machine can still starve the telemetry publisher (a real, counted loss);
    // nothing else may warn: no overdriven fingers, no Zenoh gossip notice.
    let warnings: Vec<&str> = output
        .lines()
        .filter(|line| line.contains("WARN") && !line.contains("telemetry frame(s) dropped"))
        .collect();
    assert!(warnings.is_empty(), "{warnings:#?}");
}
