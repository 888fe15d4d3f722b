//! Keys, certificates and S/MIME signatures, as DDS Security's builtin plugins want them:
//! elliptic-curve prime256v1 keys (DDS Security §9.3.1), X.509 certificates signed with
//! ECDSA-SHA256, and documents signed as clear-text S/MIME (`multipart/signed`, the content a
//! `text/plain` part, the signer's certificate inside the PKCS#7 signature) — what
//! `openssl smime -sign -text` writes and every DDS Security implementation reads.

use std::time::{SystemTime, UNIX_EPOCH};

use openssl::asn1::{Asn1Integer, Asn1Time};
use openssl::bn::{BigNum, MsbOption};
use openssl::ec::{EcGroup, EcKey};
use openssl::hash::MessageDigest;
use openssl::nid::Nid;
use openssl::pkcs7::{Pkcs7, Pkcs7Flags};
use openssl::pkey::{PKey, Private};
use openssl::stack::Stack;
use openssl::x509::extension::{BasicConstraints, KeyUsage};
use openssl::x509::{X509, X509Builder, X509NameBuilder};

use crate::SecurityError;

/// Seconds a certificate is valid for: ten years, as `ros2 security` issues them.
pub const VALIDITY_S: i64 = 3650 * 86_400;
/// A certificate's validity starts this long before its creation (clock skew between hosts).
pub const BACKDATE_S: i64 = 86_400;

fn ssl(what: &str) -> impl Fn(openssl::error::ErrorStack) -> SecurityError + '_ {
    move |e| SecurityError::Crypto(format!("{what}: {e}"))
}

/// A fresh prime256v1 key.
pub fn new_key() -> Result<PKey<Private>, SecurityError> {
    let group = EcGroup::from_curve_name(Nid::X9_62_PRIME256V1).map_err(ssl("prime256v1"))?;
    let key = EcKey::generate(&group).map_err(ssl("generating a key"))?;
    PKey::from_ec_key(key).map_err(ssl("wrapping a key"))
}

/// The validity of a certificate issued at `now` (Unix seconds): `(not_before, not_after)`.
pub fn validity(now: i64) -> (i64, i64) {
    (now - BACKDATE_S, now + VALIDITY_S)
}

/// Seconds since the Unix epoch.
pub fn unix_now() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_secs()).unwrap_or(i64::MAX))
}

/// A certificate for `key` with the subject `CN=common_name`, valid over `validity`
/// (Unix seconds), signed by `issuer` (its certificate and key), or self-signed when `issuer`
/// is `None`. `ca` marks a certificate authority (basic constraints `CA:TRUE, pathlen:1`,
/// critical, key usage certificate and CRL signing).
pub fn certificate(
    key: &PKey<Private>,
    common_name: &str,
    validity: (i64, i64),
    ca: bool,
    issuer: Option<(&X509, &PKey<Private>)>,
) -> Result<X509, SecurityError> {
    let mut name = X509NameBuilder::new().map_err(ssl("a certificate name"))?;
    name.append_entry_by_nid(Nid::COMMONNAME, common_name)
        .map_err(ssl("the certificate's common name"))?;
    let name = name.build();
    let mut b = X509Builder::new().map_err(ssl("a certificate"))?;
    b.set_version(2).map_err(ssl("the certificate version"))?;
    let mut serial = BigNum::new().map_err(ssl("a serial number"))?;
    serial
        .rand(159, MsbOption::MAYBE_ZERO, false)
        .map_err(ssl("a serial number"))?;
    let serial = Asn1Integer::from_bn(&serial).map_err(ssl("a serial number"))?;
    b.set_serial_number(&serial)
        .map_err(ssl("the serial number"))?;
    b.set_subject_name(&name).map_err(ssl("the subject"))?;
    let (issuer_name, signer) = match issuer {
        Some((cert, key)) => (cert.subject_name(), key),
        None => (name.as_ref(), key),
    };
    b.set_issuer_name(issuer_name).map_err(ssl("the issuer"))?;
    b.set_pubkey(key).map_err(ssl("the public key"))?;
    let not_before = Asn1Time::from_unix(validity.0).map_err(ssl("the validity start"))?;
    let not_after = Asn1Time::from_unix(validity.1).map_err(ssl("the validity end"))?;
    b.set_not_before(&not_before)
        .map_err(ssl("the validity start"))?;
    b.set_not_after(&not_after)
        .map_err(ssl("the validity end"))?;
    if ca {
        let bc = BasicConstraints::new()
            .critical()
            .ca()
            .pathlen(1)
            .build()
            .map_err(ssl("basic constraints"))?;
        b.append_extension(bc).map_err(ssl("basic constraints"))?;
        let ku = KeyUsage::new()
            .critical()
            .key_cert_sign()
            .crl_sign()
            .digital_signature()
            .build()
            .map_err(ssl("key usage"))?;
        b.append_extension(ku).map_err(ssl("key usage"))?;
    } else {
        let bc = BasicConstraints::new()
            .build()
            .map_err(ssl("basic constraints"))?;
        b.append_extension(bc).map_err(ssl("basic constraints"))?;
    }
    b.sign(signer, MessageDigest::sha256())
        .map_err(ssl("signing the certificate"))?;
    Ok(b.build())
}

/// `content` signed by `cert`/`key` as clear-text S/MIME (see the module documentation).
pub fn smime_sign(
    cert: &X509,
    key: &PKey<Private>,
    content: &[u8],
) -> Result<Vec<u8>, SecurityError> {
    let flags = Pkcs7Flags::DETACHED | Pkcs7Flags::TEXT;
    let certs = Stack::new().map_err(ssl("a certificate stack"))?;
    let signed =
        Pkcs7::sign(cert, key, &certs, content, flags).map_err(ssl("signing a document"))?;
    signed
        .to_smime(content, flags)
        .map_err(ssl("writing the S/MIME document"))
}

/// Verifies an S/MIME document signed by `ca` (as [`smime_sign`] writes it) and returns the
/// signed content (without the `text/plain` MIME header, line ends as written).
pub fn smime_verify(ca: &X509, document: &[u8]) -> Result<Vec<u8>, SecurityError> {
    let (signed, content) = Pkcs7::from_smime(document).map_err(ssl("reading S/MIME"))?;
    let mut store = openssl::x509::store::X509StoreBuilder::new().map_err(ssl("a store"))?;
    store.add_cert(ca.clone()).map_err(ssl("the CA"))?;
    let store = store.build();
    let certs = Stack::new().map_err(ssl("a certificate stack"))?;
    let mut out = Vec::new();
    signed
        .verify(
            &certs,
            &store,
            content.as_deref(),
            Some(&mut out),
            Pkcs7Flags::TEXT,
        )
        .map_err(ssl("verifying the signature"))?;
    // S/MIME canonicalises line ends to CRLF; the document was written with LF.
    let mut lf = Vec::with_capacity(out.len());
    for (i, &b) in out.iter().enumerate() {
        if !(b == b'\r' && out.get(i + 1) == Some(&b'\n')) {
            lf.push(b);
        }
    }
    Ok(lf)
}

/// `cert` was issued by `ca` (its signature verifies with the CA's key).
pub fn issued_by(cert: &X509, ca: &X509) -> Result<bool, SecurityError> {
    let key = ca.public_key().map_err(ssl("the CA's public key"))?;
    cert.verify(&key).map_err(ssl("verifying the certificate"))
}

/// A PEM private key (PKCS#8, unencrypted, as `ros2 security` writes it).
pub fn key_pem(key: &PKey<Private>) -> Result<Vec<u8>, SecurityError> {
    key.private_key_to_pem_pkcs8()
        .map_err(ssl("encoding the key"))
}

/// Reads a PEM private key.
pub fn read_key(pem: &[u8]) -> Result<PKey<Private>, SecurityError> {
    PKey::private_key_from_pem(pem).map_err(ssl("reading the key"))
}

/// A PEM certificate.
pub fn cert_pem(cert: &X509) -> Result<Vec<u8>, SecurityError> {
    cert.to_pem().map_err(ssl("encoding the certificate"))
}

/// Reads a PEM certificate.
pub fn read_cert(pem: &[u8]) -> Result<X509, SecurityError> {
    X509::from_pem(pem).map_err(ssl("reading the certificate"))
}

/// The certificate's validity as Unix seconds.
pub fn cert_validity(cert: &X509) -> Result<(i64, i64), SecurityError> {
    let epoch = Asn1Time::from_unix(0).map_err(ssl("the epoch"))?;
    let secs = |t: &openssl::asn1::Asn1TimeRef| -> Result<i64, SecurityError> {
        let d = epoch.diff(t).map_err(ssl("a certificate time"))?;
        Ok(i64::from(d.days) * 86_400 + i64::from(d.secs))
    };
    Ok((secs(cert.not_before())?, secs(cert.not_after())?))
}

/// The certificate's subject common name.
pub fn common_name(cert: &X509) -> Option<String> {
    cert.subject_name()
        .entries_by_nid(Nid::COMMONNAME)
        .next()
        .and_then(|e| e.data().to_string().ok())
}

/// Unix seconds as an XSD `dateTime` in UTC (`2026-12-18T03:40:00`), the form of a
/// permissions document's validity.
pub fn xsd_datetime(unix: i64) -> String {
    let days = unix.div_euclid(86_400);
    let secs = unix.rem_euclid(86_400);
    // Civil date from days since 1970-01-01 (proleptic Gregorian).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}",
        secs / 3600,
        secs % 3600 / 60,
        secs % 60
    )
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]
    use super::*;

    #[test]
    fn dates() {
        assert_eq!(xsd_datetime(0), "1970-01-01T00:00:00");
        assert_eq!(xsd_datetime(951_782_400), "2000-02-29T00:00:00");
        assert_eq!(xsd_datetime(1_798_070_400 + 3_723), "2026-12-24T01:02:03");
        assert_eq!(xsd_datetime(-1), "1969-12-31T23:59:59");
    }

    #[test]
    fn certificates_and_signatures() {
        let now = unix_now();
        let ca_key = new_key().unwrap();
        let ca = certificate(&ca_key, "test CA", validity(now), true, None).unwrap();
        let key = new_key().unwrap();
        let cert = certificate(
            &key,
            "/radar/sim",
            validity(now),
            false,
            Some((&ca, &ca_key)),
        )
        .unwrap();
        assert!(issued_by(&cert, &ca).unwrap());
        assert!(!issued_by(&ca, &cert).unwrap());
        assert_eq!(common_name(&cert).as_deref(), Some("/radar/sim"));
        assert_eq!(cert_validity(&cert).unwrap(), validity(now));
        let doc = b"<dds>\n  <x/>\n</dds>\n";
        let signed = smime_sign(&ca, &ca_key, doc).unwrap();
        let text = String::from_utf8(signed.clone()).unwrap();
        assert!(text.contains("multipart/signed"), "{text}");
        assert!(text.contains("Content-Type: text/plain"), "{text}");
        assert_eq!(smime_verify(&ca, &signed).unwrap(), doc.to_vec());
        // Another CA's signature does not verify; nor does a changed document.
        let other_key = new_key().unwrap();
        let other = certificate(&other_key, "other", validity(now), true, None).unwrap();
        assert!(smime_verify(&other, &signed).is_err());
        let tampered = text.replace("<x/>", "<y/>");
        assert!(smime_verify(&ca, tampered.as_bytes()).is_err());
    }
}
