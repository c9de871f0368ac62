//! Group transactions of the bus client: Sync Write, Bulk Write, Sync Read and Bulk Read
//! (replies collected by ID, a retry asks again only the devices still missing), Fast Sync /
//! Fast Bulk Read (one checked packet; falls back to the plain read when a device answers
//! Instruction Error), and broadcast Ping. Owns no single-device logic (that is `client`).

use super::client::{le, BusClient, Event, Fail, PingInfo, Status};
use super::error::BusError;
use super::exchange::{Fast, Group, Owed};
use gonio_protocol::{encode, DecodeError, ErrorNumber, FastStatus, BROADCAST_ID};
use tokio::time::Instant;

/// The data of a group read: `(id, data)` in request order.
type Replies = Result<Vec<(u8, Vec<u8>)>, BusError>;

/// The four group reads of Protocol 2.0.
#[derive(Clone, Copy, Debug)]
enum GroupRead {
    Sync,
    Bulk,
    FastSync,
    FastBulk,
}

impl GroupRead {
    /// The instruction's name in errors.
    fn name(self) -> &'static str {
        match self {
            GroupRead::Sync => "sync read",
            GroupRead::Bulk => "bulk read",
            GroupRead::FastSync => "fast sync read",
            GroupRead::FastBulk => "fast bulk read",
        }
    }
}

/// The entries of a Sync Read: the same `len` bytes at `addr` from each of `ids`.
fn same_range(addr: u16, len: u16, ids: &[u8]) -> Vec<(u8, u16, u16)> {
    ids.iter().map(|&i| (i, addr, len)).collect()
}

impl BusClient {
    /// Sync Write: `len` bytes at `addr` for each `(id, data)`. No replies.
    pub async fn sync_write<D: AsRef<[u8]>>(
        &mut self,
        addr: u16,
        len: u16,
        entries: &[(u8, D)],
    ) -> Result<(), BusError> {
        let refs: Vec<(u8, &[u8])> = entries.iter().map(|(i, d)| (*i, d.as_ref())).collect();
        let n = self.encoded("sync write", |b| encode::sync_write(b, addr, len, &refs))?;
        self.counters.transactions += 1;
        self.send(n).await
    }

    /// Sync Write of one 4-byte signed value per device (e.g. Goal Position).
    pub async fn sync_write_i32(
        &mut self,
        addr: u16,
        entries: &[(u8, i32)],
    ) -> Result<(), BusError> {
        let e: Vec<(u8, [u8; 4])> = entries.iter().map(|&(i, v)| (i, v.to_le_bytes())).collect();
        self.sync_write(addr, 4, &e).await
    }

    /// Bulk Write: `(id, addr, data)` entries. No replies.
    pub async fn bulk_write<D: AsRef<[u8]>>(
        &mut self,
        entries: &[(u8, u16, D)],
    ) -> Result<(), BusError> {
        let refs: Vec<(u8, u16, &[u8])> =
            entries.iter().map(|(i, a, d)| (*i, *a, d.as_ref())).collect();
        let n = self.encoded("bulk write", |b| encode::bulk_write(b, &refs))?;
        self.counters.transactions += 1;
        self.send(n).await
    }

    /// Sync Read: `len` bytes at `addr` from each of `ids`; `(id, data)` in request order.
    pub async fn sync_read(&mut self, addr: u16, len: u16, ids: &[u8]) -> Replies {
        self.group_read(GroupRead::Sync, &same_range(addr, len, ids)).await
    }

    /// Sync Read of one 4-byte signed value per device (e.g. Present Position).
    pub async fn sync_read_i32(
        &mut self,
        addr: u16,
        ids: &[u8],
    ) -> Result<Vec<(u8, i32)>, BusError> {
        let r = self.sync_read(addr, 4, ids).await?;
        Ok(r.into_iter().map(|(i, d)| (i, i32::from_le_bytes(le(&d)))).collect())
    }

    /// Bulk Read: `(id, addr, len)` entries; `(id, data)` in request order.
    pub async fn bulk_read(&mut self, entries: &[(u8, u16, u16)]) -> Replies {
        self.group_read(GroupRead::Bulk, entries).await
    }

    /// Fast Sync Read: as [`BusClient::sync_read`] in one reply packet; falls back to Sync Read
    /// (for this and later calls) when a device answers Instruction Error.
    pub async fn fast_sync_read(&mut self, addr: u16, len: u16, ids: &[u8]) -> Replies {
        self.group_read(GroupRead::FastSync, &same_range(addr, len, ids)).await
    }

    /// Fast Bulk Read: as [`BusClient::bulk_read`] in one reply packet, with the same fallback.
    pub async fn fast_bulk_read(&mut self, entries: &[(u8, u16, u16)]) -> Replies {
        self.group_read(GroupRead::FastBulk, entries).await
    }

    /// Every group read: the fast kinds in one packet unless a device has refused them (then,
    /// and from then on, the plain kind), the plain kinds one reply per device.
    async fn group_read(&mut self, kind: GroupRead, entries: &[(u8, u16, u16)]) -> Replies {
        if entries.is_empty() {
            return Ok(Vec::new());
        }
        let what = kind.name();
        let sync = matches!(kind, GroupRead::Sync | GroupRead::FastSync);
        let fast = matches!(kind, GroupRead::FastSync | GroupRead::FastBulk);
        unique_ids(what, entries)?;
        if fast && !self.fast_unsupported {
            let n = if sync {
                let ids: Vec<u8> = entries.iter().map(|e| e.0).collect();
                self.encoded(what, |b| encode::fast_sync_read(b, entries[0].1, entries[0].2, &ids))?
            } else {
                self.encoded(what, |b| encode::fast_bulk_read(b, entries))?
            };
            match self.transact(what, Fast { n, entries }).await? {
                FastOutcome::Blocks(statuses) => return self.check_all(what, statuses).await,
                FastOutcome::Unsupported => {
                    self.fast_unsupported = true;
                    self.counters.fast_fallbacks += 1;
                    self.counters.transactions -= 1; // the plain read counts itself
                }
            }
        }
        let what = if sync { GroupRead::Sync.name() } else { GroupRead::Bulk.name() };
        let got = vec![None; entries.len()];
        let statuses = self.transact(what, Group { entries, sync, got }).await?;
        self.check_all(what, statuses).await
    }

    /// Collects owed replies into `got` (by request index) until all are in or `deadline`.
    /// A CRC Error status (the device saw a corrupted request) counts as missing.
    pub(super) async fn await_group(
        &mut self,
        deadline: Instant,
        owed: &[Owed],
        got: &mut [Option<Status>],
    ) -> Result<(), Fail> {
        let mut corrupt = None;
        loop {
            if owed.iter().all(|o| got[o.index].is_some()) {
                return Ok(());
            }
            match self.next_event(deadline).await.map_err(Fail::Io)? {
                None => {
                    let missing = owed.iter().find(|o| got[o.index].is_none()).map_or(0, |o| o.id);
                    return Err(match corrupt {
                        Some((who, error)) => Fail::Corrupt { who, error },
                        None => Fail::Timeout { missing },
                    });
                }
                Some(Event::Status(s)) => {
                    let slot = owed.iter().find(|o| {
                        o.id == s.id
                            && got[o.index].is_none()
                            && (s.data.len() == o.len || s.error.error.is_some())
                    });
                    match slot {
                        Some(_) if s.error.error == Some(ErrorNumber::Crc) => {
                            corrupt = Some((
                                s.id,
                                DecodeError::Crc { id: s.id, computed: 0, received: 0 },
                            ));
                        }
                        Some(o) => got[o.index] = Some(s),
                        None => self.counters.stale += 1,
                    }
                }
                Some(Event::Bad(e)) => {
                    let who = match e {
                        DecodeError::Crc { id, .. } => id,
                        _ => owed.iter().find(|o| got[o.index].is_none()).map_or(0, |o| o.id),
                    };
                    corrupt = Some((who, e));
                }
                Some(_) => self.counters.stale += 1,
            }
        }
    }

    /// Alerts first (most severe), then error numbers, in request order; else the data.
    async fn check_all(&mut self, what: &'static str, statuses: Vec<Status>) -> Replies {
        if let Some(s) = statuses.iter().find(|s| s.error.alert).cloned() {
            return self.check(what, s).await.map(|_| Vec::new());
        }
        if let Some(s) = statuses.iter().find(|s| s.error.error.is_some()).cloned() {
            return self.check(what, s).await.map(|_| Vec::new());
        }
        Ok(statuses.into_iter().map(|s| (s.id, s.data)).collect())
    }

    pub(super) async fn await_fast(
        &mut self,
        deadline: Instant,
        entries: &[(u8, u16, u16)],
    ) -> Result<FastOutcome, Fail> {
        let mut corrupt = None;
        loop {
            match self.next_event(deadline).await.map_err(Fail::Io)? {
                None => {
                    return Err(match corrupt {
                        Some((who, error)) => Fail::Corrupt { who, error },
                        None => Fail::Timeout { missing: entries[0].0 },
                    })
                }
                Some(Event::Status(s))
                    if s.error.error == Some(ErrorNumber::Instruction)
                        && entries.iter().any(|e| e.0 == s.id) =>
                {
                    return Ok(FastOutcome::Unsupported);
                }
                Some(Event::Fast(bytes)) => match split_fast(&bytes, entries) {
                    Ok(statuses) => {
                        if statuses.iter().any(|s| s.error.error == Some(ErrorNumber::Instruction))
                        {
                            return Ok(FastOutcome::Unsupported);
                        }
                        return Ok(FastOutcome::Blocks(statuses));
                    }
                    Err((who, e)) => {
                        self.counters.crc_errors +=
                            u64::from(matches!(e, DecodeError::BlockCrc { .. }));
                        return Err(Fail::Corrupt { who, error: e });
                    }
                },
                Some(Event::Bad(e)) => corrupt = Some((BROADCAST_ID, e)),
                Some(_) => self.counters.stale += 1,
            }
        }
    }

    /// Broadcast Ping: every device that answers within the listening window, by ID.
    pub async fn broadcast_ping(&mut self) -> Result<Vec<PingInfo>, BusError> {
        let n = self.encoded("broadcast ping", |b| encode::ping(b, BROADCAST_ID))?;
        self.counters.transactions += 1;
        self.send(n).await?;
        let deadline = Instant::now() + self.timing.broadcast_ping_window(self.slack);
        let mut found: Vec<PingInfo> = Vec::new();
        while let Some(ev) = self.next_event(deadline).await? {
            match ev {
                Event::Status(s) if s.data.len() == 3 && s.error.error.is_none() => {
                    if !found.iter().any(|p| p.id == s.id) {
                        let d = &s.data;
                        found.push(PingInfo {
                            id: s.id,
                            model: u16::from_le_bytes([d[0], d[1]]),
                            firmware: d[2],
                            alert: s.error.alert,
                        });
                    }
                }
                Event::Status(_) | Event::Fast(_) => self.counters.stale += 1,
                Event::Echo | Event::Bad(_) => {}
            }
        }
        found.sort_by_key(|p| p.id);
        Ok(found)
    }
}

/// How a Fast read ended: the blocks, or a device that does not know the instruction.
pub(super) enum FastOutcome {
    Blocks(Vec<Status>),
    Unsupported,
}

/// Splits a Fast reply by the request's lengths; every block must come from the listed ID.
fn split_fast(bytes: &[u8], entries: &[(u8, u16, u16)]) -> Result<Vec<Status>, (u8, DecodeError)> {
    let f = FastStatus::parse(bytes).map_err(|e| (BROADCAST_ID, e))?;
    let mut out = Vec::with_capacity(entries.len());
    for (k, b) in f.blocks(entries.iter().map(|e| e.2)).enumerate() {
        let b = b.map_err(|e| (entries.get(k).map_or(BROADCAST_ID, |e| e.0), e))?;
        let want = entries[k].0;
        if b.id != want {
            return Err((want, DecodeError::BadId(b.id)));
        }
        out.push(Status { id: b.id, error: b.error, data: b.data.to_vec() });
    }
    Ok(out)
}

/// A group read lists each ID once (devices answer for their first entry only).
fn unique_ids(what: &'static str, entries: &[(u8, u16, u16)]) -> Result<(), BusError> {
    for (k, e) in entries.iter().enumerate() {
        if e.0 == BROADCAST_ID || entries[..k].iter().any(|p| p.0 == e.0) {
            return Err(BusError::Request {
                what,
                reason: format!("ID {} listed twice or broadcast", e.0),
            });
        }
    }
    Ok(())
}
