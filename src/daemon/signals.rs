//! The signals that stop the daemon: SIGINT (Ctrl-C) and SIGTERM. Owns only waiting for them;
//! what stopping means (e-stop, mark interrupted, exit within 2 s) is `daemon::serve`.

use tokio::signal::unix::{signal, SignalKind};

/// Resolves with the signal's name when SIGINT or SIGTERM arrives.
pub async fn terminate() -> String {
    let term = signal(SignalKind::terminate());
    let int = signal(SignalKind::interrupt());
    match (term, int) {
        (Ok(mut term), Ok(mut int)) => {
            tokio::select! {
                _ = term.recv() => "SIGTERM".to_owned(),
                _ = int.recv() => "SIGINT".to_owned(),
            }
        }
        (Err(e), _) | (_, Err(e)) => {
            tracing::warn!(
                "cannot install the signal handlers ({e}); only Ctrl-C stops the daemon"
            );
            let _ = tokio::signal::ctrl_c().await;
            "SIGINT".to_owned()
        }
    }
}
