//! One MAVLink 2 endpoint over UDP: open it from a connection string, send with our ids, and
//! receive with a read timeout so the receiving thread can notice when to stop.

use std::sync::Arc;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{Connectable, ConnectionAddress, MavConnection, MavHeader, MavlinkVersion};

use crate::MavlinkError;

/// A MAVLink connection shared by the threads that send and the one that receives.
#[derive(Clone)]
pub struct Link {
    conn: Arc<dyn MavConnection<MavMessage> + Send + Sync>,
    system_id: u8,
    component_id: u8,
}

impl Link {
    /// Opens `url` (`udpin:`, `udpout:`, `udpbcast:`) as system `system_id`, component
    /// `component_id`, speaking MAVLink 2 only. Receives wait at most `read_timeout`.
    pub fn open(url: &str, system_id: u8, component_id: u8, read_timeout: Duration) -> Result<Link, MavlinkError> {
        let bad = |e: std::io::Error| MavlinkError::Open { url: url.to_string(), source: e };
        let conn = match ConnectionAddress::parse_address(url).map_err(bad)? {
            ConnectionAddress::Udp(udp) => udp.read_timeout(read_timeout).connect::<MavMessage>().map_err(bad)?,
            _ => {
                return Err(MavlinkError::Open {
                    url: url.to_string(),
                    source: std::io::Error::other("only udpin:, udpout: and udpbcast: links are supported"),
                })
            }
        };
        let mut conn = conn;
        conn.set_protocol_version(MavlinkVersion::V2);
        conn.set_allow_recv_any_version(true);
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
