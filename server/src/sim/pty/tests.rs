//! Tests of the `pty` module.

use super::*;

#[test]
fn id_ranges_parse() {
    assert_eq!(parse_id_range("1-14").unwrap(), 1..=14);
    assert_eq!(parse_id_range("7").unwrap(), 7..=7);
    assert!(parse_id_range("5-2").is_err());
    assert!(parse_id_range("1-254").is_err());
    assert!(parse_id_range("a-b").is_err());
}

#[test]
fn series_parse_only_cli_names() {
    assert_eq!(parse_series("smcl").unwrap(), Series::Smcl);
    assert!(parse_series("smbl").is_err());
}

#[test]
fn link_is_created_and_removed() {
    let dir = std::env::temp_dir().join(format!("asha-pty-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("bus0");
    {
        let pty = PtyLink::create(&link).unwrap();
        assert!(
            std::fs::symlink_metadata(pty.link())
                .unwrap()
                .file_type()
                .is_symlink()
        );
    }
    assert!(std::fs::symlink_metadata(&link).is_err());
    let file = dir.join("regular");
    std::fs::write(&file, b"x").unwrap();
    assert!(matches!(
        PtyLink::create(&file),
        Err(PtyError::LinkOccupied(_))
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_line_speed_is_what_the_client_set() {
    let dir = std::env::temp_dir().join(format!("asha-pty-baud-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("bus0");
    let pty = PtyLink::create(&link).unwrap();
    for baud in [115_200, 1_000_000, 76_800] {
        let _client =
            crate::devices::servo::bus::SerialPortLink::open(link.to_str().unwrap(), baud).unwrap();
        assert_eq!(pty.line_baud(), Some(baud));
    }
    drop(pty);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn faults_name_emulated_servos_and_feetech_bauds() {
    let servos: Vec<SimServo> = (1..=3)
        .map(|id| SimServo::factory(ServoId::new(id).unwrap(), Series::Sts))
        .collect();
    let options = |faults: SimBusFaults| SimBusOptions {
        link: PathBuf::from("/nonexistent"),
        servos: servos.clone(),
        baud: 1_000_000,
        drop: 0.0,
        corrupt: 0.0,
        faults,
    };
    let bus = build_sim_bus(&options(SimBusFaults {
        duplicate: vec![2],
        dead: vec![3],
        ..SimBusFaults::default()
    }))
    .unwrap();
    assert_eq!(bus.servos().len(), 4);
    assert!(bus.servo(3).unwrap().dead);
    assert!(
        build_sim_bus(&options(SimBusFaults {
            dead: vec![9],
            ..SimBusFaults::default()
        }))
        .is_err()
    );
    assert!(
        build_sim_bus(&options(SimBusFaults {
            servo_baud: vec![(1, 9600)],
            ..SimBusFaults::default()
        }))
        .is_err()
    );
    assert_eq!(describe_servos(&servos), "3 emulated sts servos, ids 1-3");
    assert_eq!(parse_id_value("x", "3=0x20").unwrap(), (3, 0x20));
    assert!(parse_id_value("x", "300=1").is_err());
}
