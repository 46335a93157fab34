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
