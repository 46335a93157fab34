//! `GET /api/recordings` and `GET /api/recordings/{name}`: the robot's recordings folder
//! (`[record] dir`) listed and its files served for download (HTTP ranges, so an interrupted
//! download resumes). Files not finished yet (the running recording and one still being
//! finished after a stop, with their split parts) are listed as `active` and never served: an
//! unfinished MCAP file has no summary yet.

use std::path::Path;
use std::time::UNIX_EPOCH;

use serde::Serialize;

/// One recording file in the folder.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RecordingFile {
    /// The file name (what the download route takes).
    pub name: String,
    /// Its size, bytes.
    pub size_bytes: u64,
    /// When it was last written, milliseconds since the Unix epoch (null if the file system
    /// does not say).
    pub modified_unix_ms: Option<u64>,
    /// Still being written: listed, not served.
    pub active: bool,
}

/// The folder's listing.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Listing {
    /// The recordings, newest first (then by name).
    pub recordings: Vec<RecordingFile>,
    /// Entries of the folder that are not recordings the route can serve (other names,
    /// folders, links), counted, not listed.
    pub skipped: u64,
}

/// Whether `name` is the file of an unfinished recording or one of its split parts
/// (`<stem>-NNN.mcap`, as `record::writer::split_path` names them). Pure.
pub fn is_unfinished(name: &str, unfinished: &[String]) -> bool {
    unfinished.iter().any(|file| {
        if name == file {
            return true;
        }
        let stem = file.strip_suffix(".mcap").unwrap_or(file);
        name.strip_prefix(stem)
            .and_then(|rest| rest.strip_prefix('-'))
            .and_then(|rest| rest.strip_suffix(".mcap"))
            .is_some_and(|index| index.len() >= 3 && index.bytes().all(|b| b.is_ascii_digit()))
    })
}

/// A name the download route serves: an identifier with the `.mcap` extension. Pure.
pub fn is_servable_name(name: &str) -> bool {
    name.strip_suffix(".mcap")
        .is_some_and(asha_protocol::validate::is_identifier)
}

/// Lists the recordings of `dir`. A folder that does not exist yet (it is created at the first
/// `start_recording`) lists empty; one that cannot be read is an error.
pub fn list(dir: &Path, unfinished: &[String]) -> std::io::Result<Listing> {
    let entries = match std::fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(error) if error.kind() == std::io::ErrorKind::NotFound => {
            return Ok(Listing {
                recordings: Vec::new(),
                skipped: 0,
            });
        }
        Err(error) => return Err(error),
    };
    let mut recordings = Vec::new();
    let mut skipped = 0;
    for entry in entries {
        let entry = entry?;
        // The entry's own type: a symbolic link is skipped, never followed.
        let is_file = entry.file_type()?.is_file();
        let name = entry.file_name().into_string().ok();
        let Some(name) = name.filter(|name| is_file && is_servable_name(name)) else {
            skipped += 1;
            continue;
        };
        let metadata = entry.metadata()?;
        let modified_unix_ms = metadata
            .modified()
            .ok()
            .and_then(|time| time.duration_since(UNIX_EPOCH).ok())
            .map(|age| u64::try_from(age.as_millis()).unwrap_or(u64::MAX));
        recordings.push(RecordingFile {
            active: is_unfinished(&name, unfinished),
            name,
            size_bytes: metadata.len(),
            modified_unix_ms,
        });
    }
    recordings.sort_by(|a, b| {
        b.modified_unix_ms
            .cmp(&a.modified_unix_ms)
            .then_with(|| a.name.cmp(&b.name))
    });
    Ok(Listing {
        recordings,
        skipped,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_and_its_split_parts_are_unfinished_others_not() {
        let unfinished = vec!["run.mcap".to_owned()];
        assert!(is_unfinished("run.mcap", &unfinished));
        assert!(is_unfinished("run-001.mcap", &unfinished));
        assert!(is_unfinished("run-1234.mcap", &unfinished));
        assert!(!is_unfinished("run-01.mcap", &unfinished));
        assert!(!is_unfinished("run-abc.mcap", &unfinished));
        assert!(!is_unfinished("runner.mcap", &unfinished));
        assert!(!is_unfinished("run-001.txt", &unfinished));
        assert!(!is_unfinished("run.mcap", &[]));
    }

    #[test]
    fn only_identifier_mcap_names_are_served() {
        assert!(is_servable_name("session-17.mcap"));
        assert!(!is_servable_name("session-17"));
        assert!(!is_servable_name("../x.mcap"));
        assert!(!is_servable_name(".mcap"));
        assert!(!is_servable_name("a b.mcap"));
    }

    #[test]
    fn the_listing_holds_the_recordings_newest_first_and_counts_the_rest() {
        let dir = tempfile::tempdir().unwrap();
        let write = |name: &str, bytes: usize, age_s: u64| {
            let path = dir.path().join(name);
            std::fs::write(&path, vec![0u8; bytes]).unwrap();
            let time = std::time::SystemTime::now() - std::time::Duration::from_secs(age_s);
            std::fs::File::options()
                .write(true)
                .open(&path)
                .unwrap()
                .set_modified(time)
                .unwrap();
        };
        write("old.mcap", 10, 100);
        write("new.mcap", 20, 1);
        write("new-001.mcap", 5, 50);
        write("notes.txt", 3, 1);
        std::fs::create_dir(dir.path().join("sub.mcap")).unwrap();
        #[cfg(unix)]
        std::os::unix::fs::symlink("/etc/hostname", dir.path().join("link.mcap")).unwrap();
        let listing = list(dir.path(), &["new.mcap".to_owned()]).unwrap();
        let names: Vec<_> = listing.recordings.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(names, ["new.mcap", "new-001.mcap", "old.mcap"]);
        assert_eq!(listing.recordings[0].size_bytes, 20);
        assert!(listing.recordings[0].active && listing.recordings[1].active);
        assert!(!listing.recordings[2].active);
        assert_eq!(listing.skipped, if cfg!(unix) { 3 } else { 2 });
    }

    #[test]
    fn a_missing_folder_lists_empty_and_a_file_in_its_place_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let listing = list(&dir.path().join("not-yet"), &[]).unwrap();
        assert!(listing.recordings.is_empty());
        let file = dir.path().join("plain");
        std::fs::write(&file, b"x").unwrap();
        assert!(list(&file, &[]).is_err());
    }
}
