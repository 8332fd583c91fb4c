//! Optional TLS (`--tls-cert`, `--tls-key`): rustls with the ring provider, certificate chain
//! and private key from PEM files. For the lab network, where the token would otherwise
//! cross it in clear text.

use std::sync::Arc;

use anyhow::Context;
use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer};

use crate::config::TlsFiles;

/// Accepts TLS connections (cheap to clone).
pub type Acceptor = tokio_rustls::TlsAcceptor;

/// Reads the PEM files and builds the acceptor (HTTP/1.1 only, announced by ALPN).
pub fn acceptor(files: &TlsFiles) -> anyhow::Result<Acceptor> {
    let certs: Vec<CertificateDer<'static>> = CertificateDer::pem_file_iter(&files.cert_chain)
        .with_context(|| {
            format!(
                "could not read the TLS certificate {}",
                files.cert_chain.display()
            )
        })?
        .collect::<Result<_, _>>()
        .with_context(|| {
            format!(
                "{} is not a PEM certificate chain",
                files.cert_chain.display()
            )
        })?;
    if certs.is_empty() {
        anyhow::bail!(
            "{} holds no certificate (expected -----BEGIN CERTIFICATE-----)",
            files.cert_chain.display()
        );
    }
    let key = PrivateKeyDer::from_pem_file(&files.private_key).with_context(|| {
        format!(
            "could not read a PEM private key from {}",
            files.private_key.display()
        )
    })?;
    // ring, not aws-lc-rs: no C/cmake toolchain needed to build. rustls deprecates it for
    // lacking post-quantum key exchange, which a lab network does not need to resist.
    #[allow(deprecated, reason = "ring: see above")]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let mut config = rustls::ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .context("TLS protocol versions")?
        .with_no_client_auth()
        .with_single_cert(certs, key)
        .with_context(|| {
            format!(
                "the key {} does not fit the certificate {}",
                files.private_key.display(),
                files.cert_chain.display()
            )
        })?;
    config.alpn_protocols = vec![b"http/1.1".to_vec()];
    Ok(tokio_rustls::TlsAcceptor::from(Arc::new(config)))
}
