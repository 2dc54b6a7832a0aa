//! A bridge's claim on its host's agents, declared as a Zenoh liveliness token, and the
//! check that no other bridge of the run holds one on them; what a
//! claim is and how its token reads are the protocol's
//! ([`swarmrt_protocol::bridge::claims`]).

pub use swarmrt_protocol::bridge::claims::*;

use std::time::Duration;

use zenoh::Wait;

use crate::auth::HostKey;

/// Declares this bridge's claim; it lasts as long as the token is kept.
pub fn declare(
    session: &zenoh::Session,
    run: &str,
    claim: &Claim,
    key: &HostKey,
) -> swarmrt_runtime::Result<zenoh::liveliness::LivelinessToken> {
    session
        .liveliness()
        .declare_token(token_key(run, claim, key))
        .wait()
        .map_err(crate::link::zerr("liveliness token"))
}

/// The longest the claim check asks the other bridges for their claims.
const CLAIM_QUERY_MAX: Duration = Duration::from_secs(2);

/// Refuses to start if another bridge of the run already claims this host or any of
/// these agents (claims without the run's key are nobody's). Asks for at most `wait`.
pub fn check_unclaimed(
    session: &zenoh::Session,
    run: &str,
    own: &Claim,
    wait: Duration,
    key: &HostKey,
) -> swarmrt_runtime::Result<()> {
    let replies = session
        .liveliness()
        .get(tokens(run))
        .timeout(wait.min(CLAIM_QUERY_MAX))
        .wait()
        .map_err(crate::link::zerr("liveliness query"))?;
    while let Ok(reply) = replies.recv() {
        let Ok(sample) = reply.result() else { continue };
        // A claim without the run's key is nobody's: it neither blocks nor counts.
        let Some(Ok(other)) = parse(run, sample.key_expr().as_str(), key) else {
            continue;
        };
        let overlap = overlap(&other, own);
        if other.host == own.host || (overlap && other.host != 0) {
            return Err(swarmrt_runtime::InputError::Other(format!(
                "--ids {}..{}: host {} of run `{run}` already bridges agents {}..{} (give each host its own --host and --ids)",
                own.ids.start, own.ids.end, other.host, other.ids.start, other.ids.end
            ))
            .into());
        }
        if overlap {
            return Err(swarmrt_runtime::InputError::Other(format!(
                "--ids {}..{}: the clock's host runs agents {}..{} itself",
                own.ids.start, own.ids.end, other.ids.start, other.ids.end
            ))
            .into());
        }
    }
    Ok(())
}
