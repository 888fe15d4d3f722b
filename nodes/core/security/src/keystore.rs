//! A keystore in the layout `ros2 security` creates and rcl reads:
//!
//! ```text
//! KEYSTORE/
//!   public/ca.cert.pem                 the keystore's CA certificate
//!   public/identity_ca.cert.pem        -> ca.cert.pem (the identity CA role)
//!   public/permissions_ca.cert.pem     -> ca.cert.pem (the permissions CA role)
//!   private/ca.key.pem                 the CA's private key (mode 0600)
//!   private/identity_ca.key.pem        -> ca.key.pem
//!   private/permissions_ca.key.pem     -> ca.key.pem
//!   enclaves/governance.xml            the governance document
//!   enclaves/governance.p7s            ... signed by the permissions CA
//!   enclaves/<enclave>/                one per enclave, e.g. enclaves/radar/sim for /radar/sim
//!     cert.pem, key.pem                its identity (subject CN=<enclave>, issued by the
//!                                      identity CA) and private key (mode 0600)
//!     identity_ca.cert.pem, permissions_ca.cert.pem, governance.p7s   links to the above
//!     permissions.xml, permissions.p7s its permissions, signed by the permissions CA
//! ```
//!
//! As with `ros2 security`, one CA holds both roles (the role files are relative symbolic
//! links, so a keystore can be moved); a keystore whose role files are separate CAs is read
//! the same way. Keys are prime256v1, certificates valid for ten years.

use std::path::{Path, PathBuf};

use openssl::pkey::{PKey, Private};
use openssl::x509::X509;

use crate::documents::{self, Domains, Permissions};
use crate::pki;
use crate::{ENCLAVE_FILES, SecurityError, validate_enclave_name};

const PUBLIC: &str = "public";
const PRIVATE: &str = "private";
const ENCLAVES: &str = "enclaves";
/// The common name of a keystore's CA.
pub const CA_COMMON_NAME: &str = "RADAR keystore CA";

/// A keystore on disk (see the module documentation).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keystore {
    root: PathBuf,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> SecurityError + '_ {
    move |e| SecurityError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn read(path: &Path) -> Result<Vec<u8>, SecurityError> {
    std::fs::read(path).map_err(io(path))
}

/// Writes `bytes` to `path` through a temporary file beside it (never a half-written file);
/// `private` files get mode 0600.
fn write(path: &Path, bytes: &[u8], private: bool) -> Result<(), SecurityError> {
    use std::io::Write as _;
    use std::os::unix::fs::OpenOptionsExt as _;
    let tmp = path.with_extension("tmp~");
    let _ = std::fs::remove_file(&tmp);
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(if private { 0o600 } else { 0o644 })
        .open(&tmp)
        .map_err(io(&tmp))?;
    f.write_all(bytes).map_err(io(&tmp))?;
    f.sync_all().map_err(io(&tmp))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(io(path))
}

/// A relative symbolic link `link` → `target` (both in `dir`'s tree), replacing what `link`
/// was.
fn link(target: &Path, link: &Path) -> Result<(), SecurityError> {
    if std::fs::symlink_metadata(link).is_ok() {
        std::fs::remove_file(link).map_err(io(link))?;
    }
    std::os::unix::fs::symlink(target, link).map_err(io(link))
}

fn mkdir(path: &Path, private: bool) -> Result<(), SecurityError> {
    use std::os::unix::fs::DirBuilderExt as _;
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(if private { 0o700 } else { 0o755 })
        .create(path)
        .map_err(io(path))
}

impl Keystore {
    /// The keystore at `root` (not checked; see [`Keystore::open`]).
    pub fn at(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    /// The keystore's directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The files that make a directory a keystore (as `ros2 security` checks it).
    pub fn required_files(&self) -> [PathBuf; 5] {
        [
            self.root.join(PUBLIC).join("identity_ca.cert.pem"),
            self.root.join(PUBLIC).join("permissions_ca.cert.pem"),
            self.root.join(PRIVATE).join("identity_ca.key.pem"),
            self.root.join(PRIVATE).join("permissions_ca.key.pem"),
            self.root.join(ENCLAVES).join("governance.p7s"),
        ]
    }

    /// Whether `root` holds a keystore (every [`Keystore::required_files`] file is there).
    pub fn exists(root: &Path) -> bool {
        Self::at(root).required_files().iter().all(|f| f.is_file())
    }

    /// Opens the keystore at `root`; an error names the first file that is missing.
    pub fn open(root: impl Into<PathBuf>) -> Result<Self, SecurityError> {
        let ks = Self::at(root);
        for f in ks.required_files() {
            if !f.is_file() {
                return Err(SecurityError::Missing {
                    path: f,
                    context: format!("keystore {}", ks.root.display()),
                });
            }
        }
        Ok(ks)
    }

    /// Creates a keystore at `root` (the directory may exist but must not hold a keystore):
    /// a new CA in both roles, and the governance document for `domains`, signed.
    pub fn create(root: impl Into<PathBuf>, domains: Domains) -> Result<Self, SecurityError> {
        let ks = Self::at(root);
        if Self::exists(&ks.root) {
            return Err(SecurityError::Invalid(format!(
                "{} already holds a keystore",
                ks.root.display()
            )));
        }
        let public = ks.root.join(PUBLIC);
        let private = ks.root.join(PRIVATE);
        let enclaves = ks.root.join(ENCLAVES);
        mkdir(&ks.root, false)?;
        mkdir(&public, false)?;
        mkdir(&private, true)?;
        mkdir(&enclaves, false)?;
        let key = pki::new_key()?;
        let cert = pki::certificate(
            &key,
            CA_COMMON_NAME,
            pki::validity(pki::unix_now()),
            true,
            None,
        )?;
        write(&private.join("ca.key.pem"), &pki::key_pem(&key)?, true)?;
        write(&public.join("ca.cert.pem"), &pki::cert_pem(&cert)?, false)?;
        for role in ["identity_ca", "permissions_ca"] {
            link(
                Path::new("ca.cert.pem"),
                &public.join(format!("{role}.cert.pem")),
            )?;
            link(
                Path::new("ca.key.pem"),
                &private.join(format!("{role}.key.pem")),
            )?;
        }
        let governance = documents::governance_xml(domains);
        write(
            &enclaves.join("governance.xml"),
            governance.as_bytes(),
            false,
        )?;
        let signed = pki::smime_sign(&cert, &key, governance.as_bytes())?;
        write(&enclaves.join("governance.p7s"), &signed, false)?;
        Ok(ks)
    }

    fn ca(&self, role: &str) -> Result<(X509, PKey<Private>), SecurityError> {
        let cert_path = self.root.join(PUBLIC).join(format!("{role}.cert.pem"));
        let key_path = self.root.join(PRIVATE).join(format!("{role}.key.pem"));
        let cert = pki::read_cert(&read(&cert_path)?).map_err(|e| e.at(&cert_path))?;
        let key = pki::read_key(&read(&key_path)?).map_err(|e| e.at(&key_path))?;
        Ok((cert, key))
    }

    /// The directory of `enclave` (`/radar/sim` → `KEYSTORE/enclaves/radar/sim`; `/` is
    /// `KEYSTORE/enclaves`).
    pub fn enclave_dir(&self, enclave: &str) -> PathBuf {
        let mut dir = self.root.join(ENCLAVES);
        for token in enclave.split('/').filter(|t| !t.is_empty()) {
            dir.push(token);
        }
        dir
    }

    /// Creates `enclave` (or updates it: an existing identity is kept, the permissions are
    /// rewritten and signed again) with `permissions` over `domains`; returns its directory.
    pub fn create_enclave(
        &self,
        enclave: &str,
        permissions: &Permissions,
        domains: Domains,
    ) -> Result<PathBuf, SecurityError> {
        validate_enclave_name(enclave)?;
        let ks = Self::open(self.root.clone())?;
        let dir = ks.enclave_dir(enclave);
        mkdir(&dir, false)?;
        let rel_root = {
            let depth = enclave.split('/').filter(|t| !t.is_empty()).count();
            let mut p = PathBuf::new();
            for _ in 0..=depth {
                p.push("..");
            }
            p
        };
        for role in ["identity_ca", "permissions_ca"] {
            let name = format!("{role}.cert.pem");
            link(&rel_root.join(PUBLIC).join(&name), &dir.join(&name))?;
        }
        if enclave.split('/').any(|t| !t.is_empty()) {
            link(
                &rel_root.join(ENCLAVES).join("governance.p7s"),
                &dir.join("governance.p7s"),
            )?;
        }
        let cert_path = dir.join("cert.pem");
        let key_path = dir.join("key.pem");
        let cert = if cert_path.is_file() && key_path.is_file() {
            pki::read_cert(&read(&cert_path)?).map_err(|e| e.at(&cert_path))?
        } else {
            let (ca, ca_key) = ks.ca("identity_ca")?;
            let key = pki::new_key()?;
            let cert = pki::certificate(
                &key,
                enclave,
                pki::validity(pki::unix_now()),
                false,
                Some((&ca, &ca_key)),
            )?;
            write(&key_path, &pki::key_pem(&key)?, true)?;
            write(&cert_path, &pki::cert_pem(&cert)?, false)?;
            cert
        };
        let validity = pki::cert_validity(&cert)?;
        let xml = documents::permissions_xml(enclave, validity, domains, permissions);
        write(&dir.join("permissions.xml"), xml.as_bytes(), false)?;
        let (pca, pca_key) = ks.ca("permissions_ca")?;
        let signed = pki::smime_sign(&pca, &pca_key, xml.as_bytes())?;
        write(&dir.join("permissions.p7s"), &signed, false)?;
        Ok(dir)
    }

    /// The enclaves in the keystore (every directory under `enclaves/` with a `key.pem`),
    /// sorted, as `ros2 security list_enclaves` prints them.
    pub fn enclaves(&self) -> Result<Vec<String>, SecurityError> {
        let base = self.root.join(ENCLAVES);
        let mut out = Vec::new();
        let mut stack = vec![base.clone()];
        while let Some(dir) = stack.pop() {
            let entries = std::fs::read_dir(&dir).map_err(io(&dir))?;
            for entry in entries {
                let entry = entry.map_err(io(&dir))?;
                let path = entry.path();
                let ty = entry.file_type().map_err(io(&path))?;
                if ty.is_dir() {
                    stack.push(path);
                } else if entry.file_name() == "key.pem"
                    && let Ok(rel) = dir.strip_prefix(&base)
                {
                    let rel: Vec<String> = rel
                        .components()
                        .map(|c| c.as_os_str().to_string_lossy().into_owned())
                        .collect();
                    out.push(format!("/{}", rel.join("/")));
                }
            }
        }
        out.sort();
        Ok(out)
    }

    /// Checks `enclave` as a participant of another implementation would: every file there,
    /// the identity issued by the identity CA for `CN=<enclave>`, and both documents signed by
    /// the permissions CA. Returns the signed permissions document's text.
    pub fn verify_enclave(&self, enclave: &str) -> Result<String, SecurityError> {
        let dir = self.enclave_dir(enclave);
        for f in ENCLAVE_FILES {
            let p = dir.join(f);
            if !p.is_file() {
                return Err(SecurityError::Missing {
                    path: p,
                    context: format!("enclave {enclave}"),
                });
            }
        }
        let cert_path = dir.join("cert.pem");
        let cert = pki::read_cert(&read(&cert_path)?).map_err(|e| e.at(&cert_path))?;
        let ica_path = dir.join("identity_ca.cert.pem");
        let ica = pki::read_cert(&read(&ica_path)?).map_err(|e| e.at(&ica_path))?;
        if !pki::issued_by(&cert, &ica)? {
            return Err(SecurityError::Invalid(format!(
                "{}: not issued by the identity CA {}",
                cert_path.display(),
                ica_path.display()
            )));
        }
        if pki::common_name(&cert).as_deref() != Some(enclave) {
            return Err(SecurityError::Invalid(format!(
                "{}: its subject is not CN={enclave}",
                cert_path.display()
            )));
        }
        let pca_path = dir.join("permissions_ca.cert.pem");
        let pca = pki::read_cert(&read(&pca_path)?).map_err(|e| e.at(&pca_path))?;
        let mut permissions = String::new();
        for doc in ["governance.p7s", "permissions.p7s"] {
            let p = dir.join(doc);
            let text = pki::smime_verify(&pca, &read(&p)?).map_err(|e| e.at(&p))?;
            if doc == "permissions.p7s" {
                permissions = String::from_utf8_lossy(&text).into_owned();
            }
        }
        Ok(permissions)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("radar-security-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn keystore_and_enclaves_in_the_sros2_layout() {
        let root = tmp("layout");
        assert!(!Keystore::exists(&root));
        let e = Keystore::open(&root).unwrap_err();
        assert!(e.to_string().contains("identity_ca.cert.pem"), "{e}");
        let ks = Keystore::create(&root, Domains::All).unwrap();
        assert!(Keystore::exists(&root));
        for f in ks.required_files() {
            assert!(f.is_file(), "{}", f.display());
        }
        assert_eq!(
            std::fs::read_link(root.join("public/identity_ca.cert.pem")).unwrap(),
            Path::new("ca.cert.pem")
        );
        use std::os::unix::fs::PermissionsExt as _;
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&root.join("private/ca.key.pem")), 0o600);
        // A second create refuses to overwrite the CA.
        let e = Keystore::create(&root, Domains::All).unwrap_err();
        assert!(e.to_string().contains("already holds a keystore"), "{e}");

        let perms = Permissions::node("/radar/sim").publishing("/radar/state");
        let dir = ks
            .create_enclave("/radar/sim", &perms, Domains::All)
            .unwrap();
        assert_eq!(dir, root.join("enclaves/radar/sim"));
        for f in ENCLAVE_FILES {
            assert!(dir.join(f).is_file(), "{f}");
        }
        assert_eq!(mode(&dir.join("key.pem")), 0o600);
        let text = ks.verify_enclave("/radar/sim").unwrap();
        assert!(text.contains("<topic>rt/radar/state</topic>"), "{text}");
        // Re-creating keeps the identity and rewrites the permissions.
        let cert = std::fs::read(dir.join("cert.pem")).unwrap();
        ks.create_enclave("/radar/sim", &Permissions::everything(), Domains::All)
            .unwrap();
        assert_eq!(std::fs::read(dir.join("cert.pem")).unwrap(), cert);
        assert!(ks.verify_enclave("/radar/sim").unwrap().contains("rt/*"));
        ks.create_enclave("/other", &Permissions::everything(), Domains::All)
            .unwrap();
        assert_eq!(ks.enclaves().unwrap(), ["/other", "/radar/sim"]);
        // A tampered permissions document no longer verifies.
        let p7s = dir.join("permissions.p7s");
        let t = std::fs::read_to_string(&p7s)
            .unwrap()
            .replace("rt/*", "rt/x");
        std::fs::write(&p7s, t).unwrap();
        let e = ks.verify_enclave("/radar/sim").unwrap_err();
        assert!(e.to_string().contains("permissions.p7s"), "{e}");
        // Bad names are refused.
        for bad in ["radar/sim", "/radar/", "/1x", "/a b", "/a//b", "/a__b"] {
            assert!(
                ks.create_enclave(bad, &perms, Domains::All).is_err(),
                "{bad}"
            );
        }
        let _ = std::fs::remove_dir_all(&root);
    }
}
