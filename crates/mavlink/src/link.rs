//! One MAVLink 2 endpoint over UDP or TCP, signed or not: open it from a connection string, send
//! with our ids, and receive with a read timeout so the receiving thread can notice when to stop.

use std::sync::Arc;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{Connectable, ConnectionAddress, MavConnection, MavHeader, MavlinkVersion, SigningConfig};

use crate::MavlinkError;

/// A MAVLink connection shared by the threads that send and the one that receives.
#[derive(Clone)]
pub struct Link {
    conn: Arc<dyn MavConnection<MavMessage> + Send + Sync>,
    system_id: u8,
    component_id: u8,
}

impl Link {
    /// Opens `url` (`udpin:`, `udpout:`, `udpbcast:`, `tcpout:`, `tcpin:`) as system `system_id`,
    /// component `component_id`, speaking MAVLink 2 only; with `signing`, every message it sends
    /// is signed with that key and every message it takes must carry a valid signature.
    /// Receives wait at most `read_timeout` (UDP; a TCP client waits 100 ms, mavlink's own).
    pub fn open(
        url: &str,
        system_id: u8,
        component_id: u8,
        read_timeout: Duration,
        signing: Option<&SigningKey>,
    ) -> Result<Link, MavlinkError> {
        let bad = |e: std::io::Error| MavlinkError::Open { url: url.to_string(), source: e };
        let mut conn = match ConnectionAddress::parse_address(url).map_err(bad)? {
            ConnectionAddress::Udp(udp) => udp.read_timeout(read_timeout).connect::<MavMessage>().map_err(bad)?,
            ConnectionAddress::Tcp(tcp) => tcp.connect::<MavMessage>().map_err(bad)?,
            #[allow(unreachable_patterns)]
            _ => {
                return Err(MavlinkError::Open {
                    url: url.to_string(),
                    source: std::io::Error::other("supported links: udpin:, udpout:, udpbcast:, tcpout:, tcpin:"),
                })
            }
        };
        conn.set_protocol_version(MavlinkVersion::V2);
        match signing {
            Some(key) => {
                // Link id 0; signed out; unsigned in refused (MAVLink 1 too).
                conn.setup_signing(Some(SigningConfig::new(key.0, 0, true, false)));
            }
            None => conn.set_allow_recv_any_version(true),
        }
        Ok(Link { conn: Arc::new(conn), system_id, component_id })
    }

    pub fn system_id(&self) -> u8 {
        self.system_id
    }

    /// Sends one message with our ids (the sequence number is the connection's).
    pub fn send(&self, msg: &MavMessage) -> Result<(), MavlinkError> {
        let header = MavHeader { system_id: u32::from(self.system_id), component_id: self.component_id, sequence: 0 };
        self.conn.send(&header, msg).map(|_| ()).map_err(|e| MavlinkError::Send(e.to_string()))
    }

    /// The next message, or `None` when the read timed out or a frame did not parse.
    pub fn recv(&self) -> Option<(MavHeader, MavMessage)> {
        // A timeout (Io) or a frame that does not parse: nothing this time.
        self.conn.recv().ok()
    }
}

/// A MAVLink 2 signing key (32 bytes), shared by the vehicle and its ground stations.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey(pub [u8; 32]);

impl std::fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SigningKey(..)")
    }
}

impl SigningKey {
    /// The key a file holds: 64 hex digits are the key itself; anything else is a passphrase,
    /// whose SHA-256 is the key (as MAVProxy's `signing setup` and QGroundControl derive it).
    /// Surrounding whitespace is not part of either.
    pub fn from_file(path: &std::path::Path) -> Result<SigningKey, MavlinkError> {
        let bad = |message: String| MavlinkError::Key { path: path.display().to_string(), message };
        let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
        let text = text.trim();
        if text.is_empty() {
            return Err(bad("the file is empty: write a passphrase or 64 hex digits".into()));
        }
        Ok(SigningKey::from_secret(text))
    }

    /// A passphrase's key, or the key 64 hex digits spell.
    pub fn from_secret(secret: &str) -> SigningKey {
        let mut key = [0u8; 32];
        if secret.len() == 64 && hex::decode_to_slice(secret, &mut key).is_ok() {
            return SigningKey(key);
        }
        use sha2::Digest;
        key.copy_from_slice(&sha2::Sha256::digest(secret.as_bytes()));
        SigningKey(key)
    }
}
