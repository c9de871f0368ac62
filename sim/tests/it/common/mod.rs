//! A minimal Protocol 2.0 host for the simulator's tests, built only on gonio-protocol's
//! encoders and decoder (the independent client): send an instruction, collect status packets
//! or raw bytes with a rig-time timeout.
#![allow(dead_code)]

use std::time::Duration;

use gonio_protocol::{encode, Decoder, Packet, StatusError};
use gonio_sim::{RigSpec, SimPort, SimRig};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// A decoded status packet, owned.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Status {
    pub id: u8,
    pub error: StatusError,
    pub params: Vec<u8>,
}

impl Status {
    pub fn u32(&self) -> u32 {
        let mut b = [0u8; 4];
        b[..self.params.len().min(4)].copy_from_slice(&self.params[..self.params.len().min(4)]);
        u32::from_le_bytes(b)
    }
    pub fn i32(&self) -> i32 {
        self.u32() as i32
    }
}

pub struct Client {
    pub port: SimPort,
    dec: Decoder<1024>,
}

/// The default rig with noise off and no faults, plus a client.
pub fn rig() -> (SimRig, Client) {
    rig_with(RigSpec { noise: false, ..RigSpec::default_rig() })
}

pub fn rig_with(spec: RigSpec) -> (SimRig, Client) {
    let sim = SimRig::start(spec).expect("spec is valid");
    let port = sim.connect();
    (sim, Client { port, dec: Decoder::new() })
}

pub fn buf() -> [u8; 512] {
    [0u8; 512]
}

impl Client {
    pub async fn send(&mut self, bytes: &[u8]) {
        self.port.write_all(bytes).await.unwrap();
    }

    /// Every byte that arrives until `quiet` passes with none.
    pub async fn raw(&mut self, quiet: Duration) -> Vec<u8> {
        let mut out = Vec::new();
        let mut b = [0u8; 1024];
        while let Ok(Ok(n)) = tokio::time::timeout(quiet, self.port.read(&mut b)).await {
            if n == 0 {
                break;
            }
            out.extend_from_slice(&b[..n]);
        }
        out
    }

    /// Status packets until `n` arrived or `timeout` passed (decode errors are skipped).
    pub async fn statuses(&mut self, n: usize, timeout: Duration) -> Vec<Status> {
        let mut got = Vec::new();
        let deadline = tokio::time::Instant::now() + timeout;
        let mut b = [0u8; 1024];
        while got.len() < n {
            let r = tokio::time::timeout_at(deadline, self.port.read(&mut b)).await;
            let Ok(Ok(k)) = r else { break };
            if k == 0 {
                break;
            }
            let mut input: &[u8] = &b[..k];
            while let Some(ev) = self.dec.feed(&mut input) {
                if let Ok(Packet::Status(s)) = ev {
                    got.push(Status { id: s.id, error: s.error, params: s.params.to_vec() });
                }
            }
        }
        got
    }

    /// Sends `pkt` and waits for one status (50 ms).
    pub async fn txn(&mut self, pkt: &[u8]) -> Option<Status> {
        self.send(pkt).await;
        self.statuses(1, Duration::from_millis(50)).await.pop()
    }

    pub async fn ping(&mut self, id: u8) -> Option<Status> {
        let mut b = buf();
        let n = encode::ping(&mut b, id).unwrap();
        self.txn(&b[..n]).await
    }

    pub async fn read(&mut self, id: u8, addr: u16, len: u16) -> Option<Status> {
        let mut b = buf();
        let n = encode::read(&mut b, id, addr, len).unwrap();
        self.txn(&b[..n]).await
    }

    pub async fn write(&mut self, id: u8, addr: u16, data: &[u8]) -> Option<Status> {
        let mut b = buf();
        let n = encode::write(&mut b, id, addr, data).unwrap();
        self.txn(&b[..n]).await
    }

    pub async fn write_ok(&mut self, id: u8, addr: u16, data: &[u8]) {
        let s = self.write(id, addr, data).await.expect("a status");
        assert!(s.error.is_ok(), "write {addr} on ID {id}: {}", s.error);
    }

    pub async fn reboot(&mut self, id: u8) -> Option<Status> {
        let mut b = buf();
        let n = encode::reboot(&mut b, id).unwrap();
        self.txn(&b[..n]).await
    }

    pub async fn sync_write_u32(&mut self, addr: u16, values: &[(u8, u32)]) {
        let data: Vec<(u8, [u8; 4])> =
            values.iter().map(|&(id, v)| (id, v.to_le_bytes())).collect();
        let entries: Vec<(u8, &[u8])> = data.iter().map(|(id, d)| (*id, &d[..])).collect();
        let mut b = buf();
        let n = encode::sync_write(&mut b, addr, 4, &entries).unwrap();
        self.send(&b[..n]).await;
    }

    pub async fn sync_read(&mut self, addr: u16, len: u16, ids: &[u8]) -> Vec<Status> {
        let mut b = buf();
        let n = encode::sync_read(&mut b, addr, len, ids).unwrap();
        self.send(&b[..n]).await;
        self.statuses(ids.len(), Duration::from_millis(50)).await
    }
}
