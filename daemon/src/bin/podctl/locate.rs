//! `podctl locate --frame N --pixel U,V`: ask the daemon where a pixel of a frame lands
//! (`?LOCATE={"frame":N,"u":U,"v":V};`) and print the TARGET, or the daemon's ERROR with a
//! non-zero exit.

use std::time::Duration;

use podd::service::gpsd_json::{LocateArgs, Message};

use crate::client::{Address, Client, runtime};
use crate::show;

/// How long to wait for the answer.
pub(crate) const ANSWER_TIMEOUT: Duration = Duration::from_secs(5);

/// Parses `U,V` (pixels, decimals allowed).
pub(crate) fn parse_pixel(s: &str) -> Result<(f64, f64), String> {
    let (u, v) = s.split_once(',').ok_or_else(|| format!("expected U,V, got '{s}'"))?;
    let num = |x: &str| -> Result<f64, String> {
        let x = x.trim();
        x.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("'{x}' is not a pixel coordinate"))
    };
    Ok((num(u)?, num(v)?))
}

/// Runs `locate`.
pub(crate) fn run(addr: &Address, frame: u64, pixel: (f64, f64), json: bool) -> anyhow::Result<()> {
    runtime()?.block_on(locate(addr, frame, pixel, json))
}

async fn locate(addr: &Address, frame: u64, (u, v): (f64, f64), json: bool) -> anyhow::Result<()> {
    let mut client = Client::connect(addr).await?;
    let req = serde_json::to_string(&LocateArgs { frame, u, v })?;
    client.send(&format!("?LOCATE={req};")).await?;
    let deadline = tokio::time::Instant::now() + ANSWER_TIMEOUT;
    loop {
        let left = deadline.saturating_duration_since(tokio::time::Instant::now());
        let Some(m) = client.next_within(left).await? else {
            anyhow::bail!(
                "podd at {addr} sent no TARGET or ERROR within {} s",
                ANSWER_TIMEOUT.as_secs()
            );
        };
        match &m.msg {
            Some(Message::Target(t)) => {
                podd::outln!("{}", if json { m.raw.clone() } else { show::target(t) })?;
                return Ok(());
            }
            Some(Message::Error(e)) => {
                if json {
                    podd::outln!("{}", m.raw)?;
                }
                anyhow::bail!("podd: {}", e.message);
            }
            _ => continue,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixels() {
        assert_eq!(parse_pixel("100,200.5"), Ok((100.0, 200.5)));
        assert_eq!(parse_pixel(" 1 , 2 "), Ok((1.0, 2.0)));
        assert!(parse_pixel("100").is_err());
        assert!(parse_pixel("a,2").is_err());
        assert!(parse_pixel("nan,2").is_err());
    }
}
