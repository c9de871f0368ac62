//! The camera on a Unix socket, for `gonio sim` (protocol in sim/README.md): one JSON request
//! per line — `{"exposure_us":N}` → a JSON header line and the raw little-endian u16 RGB
//! pixels; `{"mount":"PRESET|FILE"}`, `{"sensor":true}`, `{"truth":true}` → one JSON line.
//! Bad requests get `{"error":"…"}` and the connection stays usable. Owns only the socket.

use std::path::Path;

use serde::Deserialize;
use serde_json::json;
use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio::net::{UnixListener, UnixStream};

use crate::error::SimError;
use crate::rig::SimRig;

/// Longest request line accepted, bytes.
const MAX_LINE: usize = 64 * 1024;

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct Request {
    exposure_us: Option<u32>,
    mount: Option<String>,
    #[serde(default)]
    sensor: bool,
    #[serde(default)]
    truth: bool,
}

/// Listens on `path` (replacing a stale socket file) and serves every client until the rig
/// shuts down. Returns the server task.
pub fn serve_camera(rig: &SimRig, path: &Path) -> Result<tokio::task::JoinHandle<()>, SimError> {
    let io = |what: String| move |error| SimError::Io { what, error };
    if std::fs::symlink_metadata(path).is_ok() {
        std::fs::remove_file(path)
            .map_err(io(format!("remove stale socket {}", path.display())))?;
    }
    let _guard = rig.shared().runtime.enter();
    let listener = UnixListener::bind(path).map_err(io(format!("bind {}", path.display())))?;
    let rig = rig.clone();
    let mut stop = rig.shared().shutdown.subscribe();
    Ok(rig.shared().runtime.clone().spawn(async move {
        loop {
            tokio::select! {
                r = listener.accept() => match r {
                    Ok((stream, _)) => { tokio::spawn(client(rig.clone(), stream)); }
                    Err(e) => tracing::warn!("camera socket accept: {e}"),
                },
                _ = stop.changed() => break,
            }
        }
    }))
}

async fn client(rig: SimRig, stream: UnixStream) {
    let (rd, mut wr) = stream.into_split();
    let mut rd = BufReader::new(rd);
    let mut line = Vec::new();
    loop {
        line.clear();
        let mut limited = (&mut rd).take(MAX_LINE as u64 + 1);
        match limited.read_until(b'\n', &mut line).await {
            Ok(0) | Err(_) => return,
            Ok(_) => {}
        }
        let reply = if line.len() > MAX_LINE {
            // Too long: answer once and close (the rest of the line cannot be resynchronized).
            let _ = wr.write_all(error_line("request line longer than 64 KiB").as_bytes()).await;
            return;
        } else {
            answer(&rig, &line).await
        };
        if wr.write_all(&reply).await.is_err() {
            return;
        }
    }
}

fn error_line(msg: &str) -> String {
    format!("{}\n", json!({ "error": msg }))
}

async fn answer(rig: &SimRig, line: &[u8]) -> Vec<u8> {
    let text = String::from_utf8_lossy(line);
    let text = text.trim();
    if text.is_empty() {
        return error_line("empty request; send one JSON object per line").into_bytes();
    }
    let req: Request = match serde_json::from_str(text) {
        Ok(r) => r,
        Err(e) => return error_line(&format!("bad request: {e}")).into_bytes(),
    };
    let n = [req.exposure_us.is_some(), req.mount.is_some(), req.sensor, req.truth]
        .iter()
        .filter(|&&b| b)
        .count();
    if n != 1 {
        return error_line("send exactly one of exposure_us, mount, sensor, truth").into_bytes();
    }
    if let Some(us) = req.exposure_us {
        return match rig.camera().expose(us).await {
            Ok(frame) => {
                let (w, h) = frame.image.dimensions();
                let raw = frame.image.as_raw();
                let header = json!({
                    "width": w, "height": h, "channels": 3, "bits": 12,
                    "exposure_us": frame.exposure_us, "rig_time_s": frame.rig_time_s,
                    "bytes": raw.len() * 2,
                });
                let mut out = format!("{header}\n").into_bytes();
                out.reserve(raw.len() * 2);
                for v in raw {
                    out.extend_from_slice(&v.to_le_bytes());
                }
                out
            }
            Err(e) => error_line(&e.to_string()).into_bytes(),
        };
    }
    if let Some(m) = req.mount {
        return match rig.mount_resolved(&m) {
            Ok(()) => format!("{}\n", json!({ "ok": true, "mounted": m })).into_bytes(),
            Err(e) => error_line(&e.to_string()).into_bytes(),
        };
    }
    if req.sensor {
        return match serde_json::to_string(&rig.camera().sensor()) {
            Ok(s) => format!("{s}\n").into_bytes(),
            Err(e) => error_line(&e.to_string()).into_bytes(),
        };
    }
    let t = rig.truth();
    let deg = |v: f64| v.to_degrees();
    let j = t.joints;
    format!(
        "{}\n",
        json!({
            "rig_time_s": t.rig_time_s,
            "theta_i_deg": deg(j.theta_i), "phi_i_deg": deg(j.phi_i),
            "theta_o_deg": deg(j.theta_o), "phi_o_deg": deg(j.phi_o),
            "sample_phi_deg": deg(j.sample_phi),
            "wi": [t.wi.x, t.wi.y, t.wi.z], "wo": [t.wo.x, t.wo.y, t.wo.z],
            "blocked": t.blocked, "intensity_w_sr": t.intensity_w_sr,
            "material": t.label, "f": t.f(),
        })
    )
    .into_bytes()
}
