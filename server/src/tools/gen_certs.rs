//! `asha-server gen-certs --out DIR`: a private CA, the robot's server certificate and one client
//! certificate per role (rcgen, ECDSA P-256), for Zenoh TLS and mTLS (docs/security.md); and the
//! usrpwd credentials `demo --secure` writes beside them.
//!
//! Files (keys are PKCS#8 PEM, written 0600):
//!
//! ```text
//! ca.pem                          the CA certificate (its key is not kept: re-run to re-issue)
//! server.pem, server-key.pem      CN asha-server, SANs localhost, 127.0.0.1, ::1 (+ --san)
//! <role>.pem, <role>-key.pem      CN = role: operator, supervisor, viewer (clientAuth)
//! credentials.json, users.txt     (demo --secure) {"<role>": {"user", "password"}}; the dictionary
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use time::{Duration, OffsetDateTime};

use crate::transport::settings::ZenohRole;

/// The names every server certificate covers.
pub const DEFAULT_SANS: [&str; 3] = ["localhost", "127.0.0.1", "::1"];

/// How long the issued certificates are valid.
const VALID_DAYS: i64 = 365;

/// A certificate and its private key, both PEM.
#[derive(Clone)]
pub struct Pem {
    /// The certificate.
    pub cert: String,
    /// The private key (PKCS#8).
    pub key: String,
}

impl std::fmt::Debug for Pem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pem").field("key", &"<redacted>").finish()
    }
}

/// Everything [`issue`] makes.
#[derive(Debug, Clone)]
pub struct Issued {
    /// The CA certificate.
    pub ca: String,
    /// The server certificate.
    pub server: Pem,
    /// One client certificate per role, CN = the role's name.
    pub clients: Vec<(ZenohRole, Pem)>,
}

fn validity(params: &mut CertificateParams) {
    params.not_before = OffsetDateTime::now_utc() - Duration::days(1);
    params.not_after = OffsetDateTime::now_utc() + Duration::days(VALID_DAYS);
}

fn leaf(
    issuer: &Issuer<'static, KeyPair>,
    cn: &str,
    sans: Vec<String>,
    usage: ExtendedKeyUsagePurpose,
) -> anyhow::Result<Pem> {
    let mut params = CertificateParams::new(sans).context("certificate names")?;
    params.distinguished_name.push(DnType::CommonName, cn);
    params.use_authority_key_identifier_extension = true;
    params.key_usages = vec![KeyUsagePurpose::DigitalSignature];
    params.extended_key_usages = vec![usage];
    validity(&mut params);
    let key = KeyPair::generate().context("generating a key")?;
    let cert = params
        .signed_by(&key, issuer)
        .with_context(|| format!("signing the {cn} certificate"))?;
    Ok(Pem {
        cert: cert.pem(),
        key: key.serialize_pem(),
    })
}

/// Issues a fresh CA, a server certificate for [`DEFAULT_SANS`] plus `extra_sans` (DNS names or
/// IP addresses) and a client certificate per role.
pub fn issue(extra_sans: &[String]) -> anyhow::Result<Issued> {
    let mut params = CertificateParams::new(Vec::<String>::new()).context("CA parameters")?;
    params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    params
        .distinguished_name
        .push(DnType::CommonName, "asha-robot-ca");
    params.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    validity(&mut params);
    let ca_key = KeyPair::generate().context("generating the CA key")?;
    let ca = params.self_signed(&ca_key).context("self-signing the CA")?;
    let issuer = Issuer::new(params, ca_key);
    let mut sans: Vec<String> = DEFAULT_SANS.iter().map(|s| (*s).to_owned()).collect();
    sans.extend(extra_sans.iter().cloned());
    let server = leaf(
        &issuer,
        "asha-server",
        sans,
        ExtendedKeyUsagePurpose::ServerAuth,
    )?;
    let clients = ZenohRole::ALL
        .into_iter()
        .map(|role| {
            leaf(
                &issuer,
                role.as_str(),
                Vec::new(),
                ExtendedKeyUsagePurpose::ClientAuth,
            )
            .map(|pem| (role, pem))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(Issued {
        ca: ca.pem(),
        server,
        clients,
    })
}

/// Writes `text` to `path`; private files are created 0600.
fn write(path: &Path, text: &str, private: bool) -> anyhow::Result<()> {
    use std::io::Write as _;
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    if private {
        use std::os::unix::fs::OpenOptionsExt as _;
        options.mode(0o600);
    }
    let _ = private;
    let mut file = options
        .open(path)
        .with_context(|| format!("creating {}", path.display()))?;
    file.write_all(text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

/// Where each file of [`write_certs`] goes in `dir`.
pub fn cert_path(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!("{name}.pem"))
}

/// Where the key of `name` goes in `dir`.
pub fn key_path(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!("{name}-key.pem"))
}

/// Writes `issued` into `dir` (created if missing); returns the files written.
pub fn write_certs(dir: &Path, issued: &Issued) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut written = Vec::new();
    let ca = cert_path(dir, "ca");
    write(&ca, &issued.ca, false)?;
    written.push(ca);
    let all = std::iter::once(("server", &issued.server)).chain(
        issued
            .clients
            .iter()
            .map(|(role, pem)| (role.as_str(), pem)),
    );
    for (name, pem) in all {
        let (cert, key) = (cert_path(dir, name), key_path(dir, name));
        write(&cert, &pem.cert, false)?;
        write(&key, &pem.key, true)?;
        written.extend([cert, key]);
    }
    Ok(written)
}

/// One role's usrpwd login, as `credentials.json` holds it.
#[derive(Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Login {
    /// User name (the role's name).
    pub user: String,
    /// Password (32 hex digits from the OS generator).
    pub password: String,
}

impl std::fmt::Debug for Login {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Login")
            .field("user", &self.user)
            .field("password", &"<redacted>")
            .finish()
    }
}

/// A fresh login per role: user = the role's name, a random password.
pub fn generate_logins() -> anyhow::Result<BTreeMap<String, Login>> {
    ZenohRole::ALL
        .into_iter()
        .map(|role| {
            let mut bytes = [0u8; 16];
            getrandom::getrandom(&mut bytes).context("reading the OS random generator")?;
            let password = bytes.iter().map(|b| format!("{b:02x}")).collect();
            Ok((
                role.as_str().to_owned(),
                Login {
                    user: role.as_str().to_owned(),
                    password,
                },
            ))
        })
        .collect()
}

/// Writes `credentials.json` (for the clients) and `users.txt` (the robot's usrpwd dictionary)
/// into `dir`, both 0600; returns their paths.
pub fn write_logins(
    dir: &Path,
    logins: &BTreeMap<String, Login>,
) -> anyhow::Result<(PathBuf, PathBuf)> {
    let credentials = dir.join("credentials.json");
    write(
        &credentials,
        &serde_json::to_string_pretty(logins).context("encoding credentials.json")?,
        true,
    )?;
    let users = dir.join("users.txt");
    let dictionary: String = logins
        .values()
        .map(|login| format!("{}:{}\n", login.user, login.password))
        .collect();
    write(&users, &dictionary, true)?;
    Ok((credentials, users))
}

/// The certificate and login of `role` from a directory [`write_certs`] and [`write_logins`]
/// filled (`ca.pem`, `<role>.pem`, `<role>-key.pem`, `credentials.json`): what a tool needs to
/// connect to a secure robot as that role. A missing file or role is an error naming it.
pub fn client_login(
    dir: &Path,
    role: ZenohRole,
) -> anyhow::Result<crate::transport::settings::ClientLogin> {
    use crate::transport::settings::{ClientLogin, Credentials, TlsSettings};
    let role = role.as_str();
    let (ca, cert, key) = (
        cert_path(dir, "ca"),
        cert_path(dir, role),
        key_path(dir, role),
    );
    for file in [&ca, &cert, &key] {
        if !file.is_file() {
            anyhow::bail!(
                "{} is missing (--secrets DIR: the directory gen-certs or demo --secure wrote)",
                file.display()
            );
        }
    }
    let path = dir.join("credentials.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let mut logins: BTreeMap<String, Login> = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a credentials file", path.display()))?;
    let login = logins
        .remove(role)
        .with_context(|| format!("{}: no login for role {role}", path.display()))?;
    Ok(ClientLogin {
        tls: TlsSettings {
            root_ca_certificate: ca,
            listen_certificate: None,
            listen_private_key: None,
            connect_certificate: Some(cert),
            connect_private_key: Some(key),
            enable_mtls: true,
        },
        credentials: Credentials {
            user: login.user,
            password: login.password,
        },
    })
}

#[cfg(test)]
mod tests;
