//! Bring-up tools end to end: the real `asha-server sim-bus` / `sim-maestro` on pseudo-terminals
//! and the real `bus`, `maestro`, `check` and `calibrate` commands against them, including a
//! bus with two servos sharing an id, a servo at another baud and a dead servo
//! (docs/bringup.md).

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use asha_tests::Proc;

const WAIT: Duration = Duration::from_secs(30);

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("asha-it-bringup-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// A running `sim-bus` (or `sim-maestro`) and the link it serves.
struct Sim {
    process: Proc,
    link: String,
}

impl Sim {
    fn bus(dir: &Path, name: &str, args: &[&str]) -> Sim {
        let link = dir.join(name).to_str().expect("utf-8 path").to_owned();
        let mut all = vec!["sim-bus", "--link", link.as_str()];
        all.extend_from_slice(args);
        Self::start(&all, link.clone(), "sim-bus:")
    }

    fn maestro(dir: &Path) -> Sim {
        let link = dir.join("maestro").to_str().expect("utf-8 path").to_owned();
        Self::start(
            &["sim-maestro", "--link", link.as_str()],
            link.clone(),
            "sim-maestro:",
        )
    }

    fn start(args: &[&str], link: String, ready: &str) -> Sim {
        let process = Proc::spawn_as_user("asha-server", args, None);
        process
            .wait_for_line(ready, WAIT)
            .unwrap_or_else(|| panic!("{ready} starts: {}", process.output()));
        Sim { process, link }
    }

    fn stop(mut self) {
        let exit = self.process.terminate(WAIT).expect("the emulator stops");
        assert!(exit.success(), "{exit:?}: {}", self.process.output());
    }
}

/// What a finished command printed.
struct Output {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

impl Output {
    /// The one error line of a failed command (exit 1, `asha-server: ...`).
    fn error_line(&self) -> &str {
        assert_eq!(self.code, Some(1), "fails: {}{}", self.stdout, self.stderr);
        let lines: Vec<&str> = self
            .stderr
            .lines()
            .filter(|l| !l.trim().is_empty())
            .collect();
        let last = lines.last().copied().unwrap_or("");
        assert!(last.starts_with("asha-server: "), "{}", self.stderr);
        last
    }

    fn ok(&self) -> &str {
        assert_eq!(
            self.code,
            Some(0),
            "succeeds: {}{}",
            self.stdout,
            self.stderr
        );
        &self.stdout
    }
}

/// Runs `asha-server args…` to its end (at most [`WAIT`]) with `input` on stdin.
fn run_with_input(args: &[&str], input: &str) -> Output {
    let mut child = Command::new(asha_tests::binary("asha-server"))
        .args(args)
        .env_remove("RUST_LOG")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawning asha-server");
    let mut stdin = child.stdin.take().expect("stdin");
    stdin.write_all(input.as_bytes()).expect("writing stdin");
    drop(stdin);
    let mut stdout = child.stdout.take().expect("stdout");
    let mut stderr = child.stderr.take().expect("stderr");
    let out_reader = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = stdout.read_to_string(&mut text);
        text
    });
    let err_reader = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = stderr.read_to_string(&mut text);
        text
    });
    let deadline = Instant::now() + WAIT;
    let status = loop {
        if let Some(status) = child.try_wait().expect("waiting") {
            break status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("asha-server {args:?} did not finish in {WAIT:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    Output {
        code: status.code(),
        stdout: out_reader.join().expect("stdout reader"),
        stderr: err_reader.join().expect("stderr reader"),
    }
}

fn run(args: &[&str]) -> Output {
    run_with_input(args, "")
}

fn bus(command: &str, port: &str, rest: &[&str]) -> Output {
    let mut args = vec!["bus", command, "--port", port];
    args.extend_from_slice(rest);
    run(&args)
}

fn scan_json(port: &str, rest: &[&str]) -> Vec<serde_json::Value> {
    let mut args = vec!["--json"];
    args.extend_from_slice(rest);
    let output = bus("scan", port, &args);
    serde_json::from_str(output.ok()).unwrap_or_else(|error| panic!("{error}: {}", output.stdout))
}

fn find(rows: &[serde_json::Value], id: u64) -> Option<&serde_json::Value> {
    rows.iter().find(|row| row["id"] == id)
}

#[test]
fn scan_finds_each_servo_at_its_baud_and_flags_a_shared_id() {
    let dir = temp_dir("scan");
    let sim = Sim::bus(
        &dir,
        "bus",
        &[
            "--ids",
            "1-4",
            "--duplicate",
            "2",
            "--dead",
            "3",
            "--servo-baud",
            "4=115200",
        ],
    );
    let rows = scan_json(&sim.link, &["--baud", "all", "--ids", "0-6"]);
    assert_eq!(rows.len(), 3, "{rows:?}");
    let one = find(&rows, 1).expect("servo 1");
    assert_eq!(one["baud"], 1_000_000);
    assert_eq!(one["series"], "sts");
    assert_eq!(one["model"], "STS3032");
    assert_eq!(one["firmware"], "3.10");
    assert_eq!(one["collision"], false);
    assert_eq!(find(&rows, 2).expect("id 2")["collision"], true);
    assert!(find(&rows, 3).is_none(), "the dead servo is not found");
    assert_eq!(find(&rows, 4).expect("servo 4")["baud"], 115_200);

    // At one baud, only the servos listening at it answer (the pty's line speed is honoured).
    let rows = scan_json(&sim.link, &["--baud", "115200", "--ids", "0-6"]);
    assert_eq!(rows.len(), 1, "{rows:?}");
    assert_eq!(rows[0]["id"], 4);

    let table = bus("scan", &sim.link, &["--baud", "all", "--ids", "0-6"]);
    let stdout = table.ok();
    assert!(stdout.contains("COLLISION"), "{stdout}");
    assert!(
        table.stderr.contains("8/8 scanning at 38400 baud"),
        "{}",
        table.stderr
    );
    sim.stop();
}

#[test]
fn failures_are_one_line_each() {
    let dir = temp_dir("errors");
    let sim = Sim::bus(
        &dir,
        "bus",
        &[
            "--ids",
            "1-3",
            "--duplicate",
            "2",
            "--dead",
            "3",
            "--error-bits",
            "1=0x20",
        ],
    );
    let line = bus("ping", &sim.link, &["--id", "3"])
        .error_line()
        .to_owned();
    assert!(line.contains("servo 3 does not answer"), "{line}");
    let line = bus("ping", &sim.link, &["--id", "2"])
        .error_line()
        .to_owned();
    assert!(line.contains("two or more servos answer to id 2"), "{line}");
    let line = bus("ping", &sim.link, &["--id", "1"])
        .error_line()
        .to_owned();
    assert!(line.contains("error bits overload (0x20)"), "{line}");
    let line = bus("ping", &sim.link, &["--id", "1", "--baud", "500000"])
        .error_line()
        .to_owned();
    assert!(
        line.contains("does not answer") && line.contains("500000"),
        "{line}"
    );
    let missing = dir.join("ttyUSB9");
    let line = bus("ping", missing.to_str().unwrap(), &["--id", "1"])
        .error_line()
        .to_owned();
    assert!(line.contains("no such port"), "{line}");

    // A port another command holds is busy.
    let holder = Proc::spawn_as_user(
        "asha-server",
        &[
            "bus",
            "monitor",
            "--port",
            &sim.link,
            "--ids",
            "1",
            "--duration-s",
            "20",
        ],
        None,
    );
    holder
        .wait_for_line("position", WAIT)
        .unwrap_or_else(|| panic!("monitor runs: {}", holder.output()));
    let line = bus("ping", &sim.link, &["--id", "1"])
        .error_line()
        .to_owned();
    assert!(line.contains("busy"), "{line}");
    drop(holder);
    sim.stop();
}

#[test]
fn eeprom_writes_need_yes_are_verified_and_never_duplicate_an_id() {
    let dir = temp_dir("eeprom");
    let sim = Sim::bus(&dir, "bus", &["--ids", "1-3"]);
    let port = sim.link.as_str();
    let line = bus("write", port, &["--id", "1", "max_temperature", "60"])
        .error_line()
        .to_owned();
    assert!(line.contains("add --yes"), "{line}");
    let done = bus(
        "write",
        port,
        &["--id", "1", "max_temperature", "60", "--yes"],
    );
    assert!(done.ok().contains("max_temperature = 60 (read back)"));
    let read = bus(
        "read",
        port,
        &["--id", "1", "max_temperature", "lock", "0x2A"],
    );
    let text = read.ok();
    assert!(
        text.contains("max_temperature") && text.contains("= 60"),
        "{text}"
    );
    assert!(
        text.contains("lock") && text.contains("= 1"),
        "locked again: {text}"
    );
    assert!(text.contains("goal_position"), "{text}");
    // SRAM writes need no --yes, and are read back too.
    bus("write", port, &["--id", "1", "goal_speed", "100"]).ok();

    let line = bus("set-id", port, &["--id", "1", "--new-id", "2", "--yes"])
        .error_line()
        .to_owned();
    assert!(line.contains("id 2 is taken"), "{line}");
    let line = bus("set-id", port, &["--id", "1", "--new-id", "9"])
        .error_line()
        .to_owned();
    assert!(line.contains("--yes"), "{line}");
    bus("set-id", port, &["--id", "1", "--new-id", "9", "--yes"]).ok();
    let rows = scan_json(port, &["--ids", "0-10"]);
    let ids: Vec<u64> = rows.iter().filter_map(|row| row["id"].as_u64()).collect();
    assert_eq!(ids, [2, 3, 9]);

    bus(
        "set-baud",
        port,
        &["--id", "9", "--new-baud", "115200", "--yes"],
    )
    .ok();
    let rows = scan_json(port, &["--baud", "all", "--ids", "0-10"]);
    assert_eq!(find(&rows, 9).expect("servo 9")["baud"], 115_200);
    assert_eq!(rows.len(), 3, "{rows:?}");
    bus("ping", port, &["--id", "9", "--baud", "115200"]).ok();
    sim.stop();
}

/// A copy of the shipped configuration with every device emulated except bus `R_ttl`, which
/// is at `link`.
fn config_with_ttl_at(dir: &Path, link: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config");
    let cfg = dir.join("cfg");
    std::fs::create_dir_all(&cfg).expect("config dir");
    for name in ["robot.toml", "open_arms.urdf", "open_arms_collision.toml"] {
        std::fs::copy(root.join(name), cfg.join(name)).expect("copying the config");
    }
    let hardware = std::fs::read_to_string(root.join("hardware.toml")).expect("hardware.toml");
    let mut text = String::new();
    let mut in_ttl = false;
    for line in hardware.lines() {
        if line.starts_with("name = ") {
            in_ttl = line == "name = \"R_ttl\"";
        }
        if line.starts_with("path = \"/dev/") {
            if in_ttl {
                text.push_str(&format!("path = \"{link}\"\n"));
            } else {
                text.push_str("path = \"emulated\"\n");
            }
        } else {
            text.push_str(line);
            text.push('\n');
        }
    }
    std::fs::write(cfg.join("hardware.toml"), text).expect("writing hardware.toml");
    cfg.join("robot.toml")
}

#[test]
fn jog_stays_within_the_urdf_limits_and_leaves_torque_as_found() {
    let dir = temp_dir("jog");
    let link = dir.join("ttl").to_str().unwrap().to_owned();
    let config = config_with_ttl_at(&dir, &link);
    let hardware = dir.join("cfg/hardware.toml");
    let sim = Sim::bus(
        &dir,
        "ttl",
        &["--hardware", hardware.to_str().unwrap(), "--bus", "R_ttl"],
    );
    let config = config.to_str().unwrap();
    let jog = |rest: &[&str]| {
        let mut args = vec!["--id", "13", "--config", config];
        args.extend_from_slice(rest);
        bus("jog", &sim.link, &args)
    };
    let moved = jog(&["--by", "200", "--speed", "1000"]);
    assert!(moved.ok().contains("moved from 300 to"), "{}", moved.stdout);
    assert!(
        moved.stdout.contains("torque off again"),
        "{}",
        moved.stdout
    );
    let torque = bus(
        "read",
        &sim.link,
        &["--id", "13", "torque_enable", "present_position"],
    );
    assert!(
        torque.ok().contains("torque_enable") && torque.stdout.contains("= 0"),
        "{}",
        torque.stdout
    );
    let line = jog(&["--by", "-400"]).error_line().to_owned();
    assert!(line.contains("outside the joint's URDF limits"), "{line}");
    let line = jog(&["--to", "9000"]).error_line().to_owned();
    assert!(line.contains("outside the joint's URDF limits"), "{line}");
    // A servo the configuration does not know is never jogged.
    let line = bus(
        "jog",
        &sim.link,
        &["--id", "40", "--config", config, "--by", "1"],
    )
    .error_line()
    .to_owned();
    assert!(line.contains("not a configured joint"), "{line}");
    // `torque` is the one command that changes torque.
    bus("torque", &sim.link, &["--id", "13", "on"]).ok();
    let held = jog(&["--by", "-100", "--speed", "1000"]);
    assert!(held.ok().contains("torque on"), "{}", held.stdout);
    sim.stop();
}

#[test]
fn monitor_prints_a_live_table_and_stops_on_count_and_on_sigterm() {
    let dir = temp_dir("monitor");
    let sim = Sim::bus(&dir, "bus", &["--ids", "1-3", "--dead", "3"]);
    let output = bus(
        "monitor",
        &sim.link,
        &["--ids", "1-3", "--count", "3", "--rate-hz", "20"],
    );
    let text = output.ok();
    assert_eq!(text.matches("position").count(), 3, "{text}");
    assert!(text.contains("  3 no answer"), "{text}");
    assert!(text.contains("monitor stopped after 3 refreshes"), "{text}");

    let mut live = Proc::spawn_as_user(
        "asha-server",
        &["bus", "monitor", "--port", &sim.link, "--ids", "1-2"],
        None,
    );
    live.wait_for_line("position", WAIT)
        .unwrap_or_else(|| panic!("monitor runs: {}", live.output()));
    let exit = live.terminate(WAIT).expect("monitor stops on SIGTERM");
    assert!(exit.success(), "{exit:?}: {}", live.output());
    assert!(
        live.output().contains("monitor stopped after"),
        "{}",
        live.output()
    );
    sim.stop();
}

#[test]
fn check_gates_run_until_calibrate_has_recorded_every_zero() {
    let dir = temp_dir("check");
    let link = dir.join("ttl").to_str().unwrap().to_owned();
    let config = config_with_ttl_at(&dir, &link);
    let config = config.to_str().unwrap().to_owned();
    let hardware = dir.join("cfg/hardware.toml");
    let hardware = hardware.to_str().unwrap().to_owned();
    let sim = Sim::bus(
        &dir,
        "ttl",
        &[
            "--hardware",
            &hardware,
            "--bus",
            "R_ttl",
            "--dead",
            "12",
            "--ids",
            "20",
        ],
    );
    let output = run(&["check", "--config", &config]);
    let line = output.error_line().to_owned();
    assert!(
        line.contains("check found 3 problem(s)"),
        "{line}\n{}",
        output.stdout
    );
    assert!(
        output
            .stdout
            .contains("R_middle_proximal_joint (id 12): missing"),
        "{}",
        output.stdout
    );
    assert!(output.stdout.contains("extra id 20"), "{}", output.stdout);
    assert!(
        output.stdout.contains("calibration.toml does not exist"),
        "{}",
        output.stdout
    );
    assert!(
        output
            .stdout
            .contains("ok    R_wrist_yaw_joint (id 7): SCS40 (scs)"),
        "{}",
        output.stdout
    );
    sim.stop();

    let sim = Sim::bus(&dir, "ttl", &["--hardware", &hardware, "--bus", "R_ttl"]);
    // Seven servos on R_ttl: Enter records each; the emulated buses are skipped.
    let output = run_with_input(&["calibrate", "--config", &config], "\n\n\n\n\n\n\n");
    let text = output.ok();
    assert!(
        text.contains("R_wrist_yaw_joint: zero at 512 ticks"),
        "{text}"
    );
    assert!(text.contains("calibrated 7 servo(s)"), "{text}");
    let calibration = std::fs::read_to_string(dir.join("cfg/calibration.toml")).expect("written");
    assert_eq!(calibration.matches("[[servo]]").count(), 7, "{calibration}");
    let output = run(&["check", "--config", &config]);
    assert!(
        output.ok().contains("check: 7 servo(s) ok, 0 problem(s)"),
        "{}",
        output.stdout
    );

    // One joint again, with the sweep to both limits and back (answers: Enter, y).
    let output = run_with_input(
        &[
            "calibrate",
            "--config",
            &config,
            "--joint",
            "R_wrist_yaw_joint",
            "--sweep",
            "--sweep-speed",
            "1000",
            "--max-load",
            "950",
        ],
        "\ny\n",
    );
    let text = output.ok();
    for limit in ["lower", "upper", "zero"] {
        assert!(
            text.contains(&format!("R_wrist_yaw_joint: {limit}: servo 7: moved")),
            "{text}"
        );
    }
    // A joint that does not exist is named with the list of the ones that do.
    let line = run(&["calibrate", "--config", &config, "--joint", "nope"])
        .error_line()
        .to_owned();
    assert!(line.contains("R_wrist_yaw_joint"), "{line}");
    sim.stop();
}

#[test]
fn maestro_scan_monitor_and_set() {
    let dir = temp_dir("maestro");
    let sim = Sim::maestro(&dir);
    let output = run(&["maestro", "scan", "--port", &sim.link]);
    let text = output.ok();
    assert_eq!(
        text.lines()
            .filter(|line| line.trim_start().starts_with(char::is_numeric))
            .count(),
        24,
        "{text}"
    );
    assert!(text.contains("errors 0x0000"), "{text}");
    let output = run(&[
        "maestro",
        "set",
        "--port",
        &sim.link,
        "--channel",
        "12",
        "--pulse-us",
        "1500",
    ]);
    assert!(
        output.ok().contains("channel 12: target 1500 µs"),
        "{}",
        output.stdout
    );
    let line = run(&[
        "maestro",
        "set",
        "--port",
        &sim.link,
        "--channel",
        "12",
        "--pulse-us",
        "3000",
    ])
    .error_line()
    .to_owned();
    assert!(line.contains("refused"), "{line}");
    let output = run(&[
        "maestro",
        "monitor",
        "--port",
        &sim.link,
        "--count",
        "2",
        "--rate-hz",
        "20",
    ]);
    assert!(
        output.ok().contains("monitor stopped after 2 refreshes"),
        "{}",
        output.stdout
    );
    let missing = dir.join("ttyACM9");
    let line = run(&["maestro", "scan", "--port", missing.to_str().unwrap()])
        .error_line()
        .to_owned();
    assert!(line.contains("no such port"), "{line}");
    sim.stop();
}
