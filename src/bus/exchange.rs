//! The bus client's one retry loop: a transaction (one device, a Sync/Bulk Read, a Fast read)
//! is tried up to `retries + 1` times — flush input, send, await the replies before a timeout
//! sized to the bytes, the latency, the return delays and the transport's slack — with
//! back-off between attempts, counted in [`super::BusCounters`]. What an attempt waits for is
//! `client`'s and `group`'s; this module owns only the looping, counting and giving up.

use super::client::{BusClient, Fail, Status};
use super::error::{BusError, Who};
use super::group::FastOutcome;
use gonio_protocol::length::{fast_block_len, fast_status_len, status_len};
use gonio_protocol::{encode, DecodeError, ErrorNumber};
use std::time::Duration;
use tokio::time::Instant;

/// A transaction as the retry loop sees it: how one attempt goes.
pub(super) trait Exchange {
    /// What a successful transaction produces.
    type Done;
    /// Who is blamed when no attempt got anything: an ID, alone or first of a group.
    fn blame(&self) -> Who;
    /// One attempt: send, then await before a deadline (its timeout stored in `timeout`). The
    /// outer error ends the transaction, the inner one is retried.
    async fn attempt(
        &mut self,
        bus: &mut BusClient,
        what: &'static str,
        final_attempt: bool,
        timeout: &mut Duration,
    ) -> Result<Result<Self::Done, Fail>, BusError>;
}

/// The `n` encoded bytes in the transmit buffer, answered by `id` with `len` data bytes.
pub(super) struct One {
    pub n: usize,
    pub id: u8,
    pub len: usize,
}

/// A Sync (`sync`) or Bulk Read of `entries`; each attempt asks only the devices whose reply
/// is still missing from `got` (by request index).
pub(super) struct Group<'a> {
    pub entries: &'a [(u8, u16, u16)],
    pub sync: bool,
    pub got: Vec<Option<Status>>,
}

/// The `n` encoded bytes of a Fast Sync/Bulk Read of `entries`: one reply packet.
pub(super) struct Fast<'a> {
    pub n: usize,
    pub entries: &'a [(u8, u16, u16)],
}

/// A group read blames its first ID until an attempt says who is missing.
fn first_of(entries: &[(u8, u16, u16)]) -> Who {
    Who::Group { missing: entries.first().map_or(0, |e| e.0) }
}

/// What one device owes in a group read: its request index, ID and data length.
#[derive(Clone, Copy)]
pub(super) struct Owed {
    pub index: usize,
    pub id: u8,
    pub len: usize,
}

impl Exchange for One {
    type Done = Status;
    fn blame(&self) -> Who {
        Who::Id(self.id)
    }
    async fn attempt(
        &mut self,
        bus: &mut BusClient,
        _what: &'static str,
        final_attempt: bool,
        timeout: &mut Duration,
    ) -> Result<Result<Status, Fail>, BusError> {
        let One { n, id, len } = *self;
        *timeout = bus.timeout(n, status_len(len), 1);
        bus.send(n).await?;
        let deadline = Instant::now() + *timeout;
        Ok(match bus.await_one(deadline, id, len).await {
            // The device saw our instruction corrupted: send it again.
            Ok(s) if s.error.error == Some(ErrorNumber::Crc) && !final_attempt => {
                Err(Fail::Corrupt {
                    who: id,
                    error: DecodeError::Crc { id, computed: 0, received: 0 },
                })
            }
            r => r,
        })
    }
}

impl Exchange for Group<'_> {
    type Done = Vec<Status>;
    fn blame(&self) -> Who {
        first_of(self.entries)
    }
    async fn attempt(
        &mut self,
        bus: &mut BusClient,
        what: &'static str,
        _final_attempt: bool,
        timeout: &mut Duration,
    ) -> Result<Result<Vec<Status>, Fail>, BusError> {
        let entries = self.entries;
        let owed: Vec<Owed> = (0..entries.len())
            .filter(|&k| self.got[k].is_none())
            .map(|k| Owed { index: k, id: entries[k].0, len: entries[k].2 as usize })
            .collect();
        let ask: Vec<(u8, u16, u16)> = owed.iter().map(|o| entries[o.index]).collect();
        let n = if self.sync {
            let ids: Vec<u8> = ask.iter().map(|e| e.0).collect();
            bus.encoded(what, |b| encode::sync_read(b, ask[0].1, ask[0].2, &ids))?
        } else {
            bus.encoded(what, |b| encode::bulk_read(b, &ask))?
        };
        let rx: usize = owed.iter().map(|o| status_len(o.len)).sum();
        *timeout = bus.timeout(n, rx, owed.len());
        bus.send(n).await?;
        let deadline = Instant::now() + *timeout;
        Ok(match bus.await_group(deadline, &owed, &mut self.got).await {
            Ok(()) => Ok(self.got.iter_mut().filter_map(Option::take).collect()),
            Err(f) => Err(f),
        })
    }
}

impl Exchange for Fast<'_> {
    type Done = FastOutcome;
    fn blame(&self) -> Who {
        first_of(self.entries)
    }
    async fn attempt(
        &mut self,
        bus: &mut BusClient,
        _what: &'static str,
        _final_attempt: bool,
        timeout: &mut Duration,
    ) -> Result<Result<FastOutcome, Fail>, BusError> {
        let blocks = self.entries.iter().map(|e| fast_block_len(e.2 as usize)).sum();
        *timeout = bus.timeout(self.n, fast_status_len(blocks), self.entries.len());
        bus.send(self.n).await?;
        let deadline = Instant::now() + *timeout;
        Ok(bus.await_fast(deadline, self.entries).await)
    }
}

impl BusClient {
    /// Timeout of an attempt: wire time of `tx` + `rx` bytes, adapter latency, `replies` return
    /// delays and the transport's scheduling slack.
    pub(super) fn timeout(&self, tx: usize, rx: usize, replies: usize) -> Duration {
        self.timing.timeout_with(tx, rx, replies, self.slack)
    }

    /// Runs `ex` with retries: THE retry loop of the client.
    pub(super) async fn transact<E: Exchange>(
        &mut self,
        what: &'static str,
        mut ex: E,
    ) -> Result<E::Done, BusError> {
        self.counters.transactions += 1;
        let attempts = self.timing.retries + 1;
        let blame = ex.blame();
        let mut last = Fail::Timeout { missing: blame.id() };
        let mut timeout = Duration::ZERO;
        for attempt in 0..attempts {
            if attempt > 0 {
                self.counters.retries += 1;
                tokio::time::sleep(self.timing.backoff(attempt)).await;
            }
            let final_attempt = attempt + 1 == attempts;
            match ex.attempt(self, what, final_attempt, &mut timeout).await? {
                Ok(done) => return Ok(done),
                Err(Fail::Io(e)) => return Err(e.into()),
                Err(f) => {
                    if let Fail::Timeout { .. } = f {
                        self.counters.timeouts += 1;
                    }
                    last = f;
                }
            }
        }
        Err(give_up(what, last, timeout, attempts, matches!(blame, Who::Group { .. })))
    }
}

/// The error for a transaction whose every attempt failed with `f` last.
fn give_up(what: &'static str, f: Fail, timeout: Duration, attempts: u32, group: bool) -> BusError {
    match f {
        Fail::Timeout { missing } => {
            let who = if group { Who::Group { missing } } else { Who::Id(missing) };
            BusError::Timeout { who, what, timeout, attempts }
        }
        Fail::Corrupt { who, error } => {
            BusError::Corrupt { who: Who::Id(who), what, attempts, source: error }
        }
        Fail::Io(e) => BusError::Io(e),
    }
}
