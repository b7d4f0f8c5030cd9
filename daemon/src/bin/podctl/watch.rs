//! `podctl watch`: stream the daemon's EO and TARGET messages (or any classes asked for: TRACK…), one
//! readable line each or the raw JSON lines with `--json`, until `--count` messages, the daemon
//! closing the connection, or Ctrl-C.

use crate::client::{Address, Client, runtime};
use crate::show;

/// What to watch.
pub(crate) struct WatchArgs {
    /// Classes shown (upper case), e.g. `EO`, `TARGET`, `TPV`; `ALL` shows everything.
    pub classes: Vec<String>,
    /// Stop after this many messages shown.
    pub count: Option<u64>,
    /// Raw JSON lines.
    pub json: bool,
}

/// Runs `watch`.
pub(crate) fn run(addr: &Address, args: &WatchArgs) -> anyhow::Result<()> {
    runtime()?.block_on(watch(addr, args))
}

async fn watch(addr: &Address, args: &WatchArgs) -> anyhow::Result<()> {
    let classes: Vec<String> = args.classes.iter().map(|c| c.trim().to_uppercase()).collect();
    let all = classes.iter().any(|c| c == "ALL");
    let mut client = Client::connect(addr).await?;
    client.send(r#"?WATCH={"enable":true,"json":true};"#).await?;
    let mut shown = 0u64;
    let ctrl_c = tokio::signal::ctrl_c();
    tokio::pin!(ctrl_c);
    loop {
        if args.count.is_some_and(|n| shown >= n) {
            break;
        }
        let m = tokio::select! {
            m = client.next() => m?,
            _ = &mut ctrl_c => {
                podd::errln!("podctl watch: interrupted after {shown} messages");
                break;
            }
        };
        let Some(m) = m else {
            anyhow::bail!("podd at {addr} closed the connection after {shown} messages");
        };
        let class = m.class.as_deref().unwrap_or("");
        // Protocol bookkeeping is never interesting here, unless asked for by name.
        if !(all || classes.iter().any(|c| c == class)) {
            continue;
        }
        let text = if args.json { m.raw.clone() } else { show::line(&m) };
        // `podctl watch | head`: a closed stdout ends the watch (exit 141, see `podd::stdio`).
        podd::outln!("{text}")?;
        shown += 1;
    }
    Ok(())
}
