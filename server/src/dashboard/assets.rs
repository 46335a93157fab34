//! The page's static files, embedded in the binary (no CDN: the robot's network is offline).
//! `assets/vendor/` holds three.js, vendored from the npm registry (its README says how it was
//! built, with its licence).

use super::api::ApiError;

/// The page.
pub const INDEX_HTML: &str = include_str!("assets/index.html");
/// The login page (`<!--note-->` is replaced by a message).
pub const LOGIN_HTML: &str = include_str!("assets/login.html");

/// One embedded file.
#[derive(Debug, Clone, Copy)]
pub struct Asset {
    /// `Content-Type`.
    pub content_type: &'static str,
    /// The bytes.
    pub bytes: &'static [u8],
}

const ASSETS: &[(&str, Asset)] = &[
    (
        "app.js",
        Asset {
            content_type: "text/javascript; charset=utf-8",
            bytes: include_bytes!("assets/app.js"),
        },
    ),
    (
        "robot3d.js",
        Asset {
            content_type: "text/javascript; charset=utf-8",
            bytes: include_bytes!("assets/robot3d.js"),
        },
    ),
    (
        "style.css",
        Asset {
            content_type: "text/css; charset=utf-8",
            bytes: include_bytes!("assets/style.css"),
        },
    ),
    (
        "vendor/three.min.js",
        Asset {
            content_type: "text/javascript; charset=utf-8",
            bytes: include_bytes!("assets/vendor/three.min.js"),
        },
    ),
    (
        "vendor/LICENSE-three.txt",
        Asset {
            content_type: "text/plain; charset=utf-8",
            bytes: include_bytes!("assets/vendor/LICENSE-three.txt"),
        },
    ),
];

/// The asset at `path` (relative to `/assets/`): 400 for a path that tries to leave the folder
/// (`..`, a backslash, an absolute path, a NUL), 404 for an unknown one.
pub fn lookup(path: &str) -> Result<Asset, ApiError> {
    let escapes = path.starts_with('/')
        || path.contains('\\')
        || path.contains('\0')
        || path
            .split('/')
            .any(|segment| segment == ".." || segment == ".");
    if escapes {
        return Err(ApiError::BadRequest(format!(
            "{path:?} is not an asset path"
        )));
    }
    ASSETS
        .iter()
        .find(|(name, _)| *name == path)
        .map(|(_, asset)| *asset)
        .ok_or_else(|| ApiError::NotFound(format!("no asset {path}")))
}
